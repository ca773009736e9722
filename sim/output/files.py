"""Writing a whole file or nothing: a reader (or a resumed sweep) never sees half of one."""

from __future__ import annotations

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
