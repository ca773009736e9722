"""Writing a whole file or nothing: a reader (or a resumed sweep) never sees half of one."""

from __future__ import annotations

import errno
from pathlib import Path


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through ``PATH.tmp`` and a rename. If the write fails (a full
    disk) the temporary file is removed, an earlier ``path`` is kept, and the OSError raised."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def write_image(path: Path, bgr) -> None:
    """Write an image (OpenCV's BGR order) to ``path``; OSError naming it if it cannot be
    written (``cv2.imwrite`` only returns False, and a half-written PNG would fail later, in
    the renderer, with no file named)."""
    import cv2  # slow to import; a model-world run writes no image

    try:
        ok = cv2.imwrite(str(path), bgr)
    except cv2.error:
        ok = False
    if not ok:
        raise OSError(errno.EIO, "cannot write the image (disk full or not writable?)", str(path))
