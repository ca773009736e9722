"""What several commands share: output folders that are never overwritten, progress bars."""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TypeVar

from tqdm import tqdm

from stereotrack.sim.errors import UsageError

T = TypeVar("T")


def refuse_existing_run(out: Path, option: str = "--out") -> None:
    """Refuse an output folder that already holds a run (nothing is ever overwritten), or
    that cannot be made (:func:`check_output_folder`)."""
    check_output_folder(out, option)
    for name in ("trajectory.csv", "summary.json", "step.csv"):
        if (out / name).exists():
            unfinished = name == "trajectory.csv" and not (out / "summary.json").exists()
            what = "an unfinished run (no summary.json)" if unfinished else f"a run ({name})"
            raise UsageError(
                f"{option} {out}: already holds {what}; choose another folder, or remove "
                f"this one to run into it again (rm -r {out})"
            )


def check_output_folder(out: Path, option: str = "--out") -> None:
    """Refuse, before any work, an output folder that cannot be made or written: a file of
    that name, a file among its parents, a name the file system refuses (a NUL byte, too
    long), a place where nothing can be created (read-only, /proc). Missing parents are fine
    (they are made, as ``mkdir -p`` does); nothing is left behind by the check."""
    try:
        if out.exists() and not out.is_dir():
            raise UsageError(f"{option} {out}: exists and is not a folder")
        base, missing = out, []
        while not base.exists():  # the nearest folder that exists
            missing.append(base.name)
            base = base.parent
        if not base.is_dir():
            raise UsageError(f"{option} {out}: {base} is a file, not a folder")
        longest = max((len(os.fsencode(n)) for n in missing), default=0)
        name_max = os.pathconf(base, "PC_NAME_MAX")
    except (OSError, ValueError) as exc:  # ENAMETOOLONG, an embedded NUL byte
        raise UsageError(f"{option} {out!s:.200}: not a usable path ({_reason(exc)})") from None
    if longest > name_max:
        raise UsageError(f"{option} {out!s:.200}: a name longer than {name_max} bytes")
    _can_create(base, out, option, folder=True)


def check_output_file(path: Path, option: str = "--out") -> None:
    """Refuse an output file path that cannot be written, before any work: its folder must
    exist and take a new file (tried, and removed), and the path must not be a folder."""
    parent = path.parent
    try:
        if path.is_dir():
            raise UsageError(f"{option} {path}: is a folder; give a file name")
        if not parent.exists():
            raise UsageError(f"{option} {path}: the folder {parent} does not exist")
        if not parent.is_dir():
            raise UsageError(f"{option} {path}: {parent} is not a folder")
        too_long = len(os.fsencode(path.name)) > os.pathconf(parent, "PC_NAME_MAX")
    except (OSError, ValueError) as exc:
        raise UsageError(f"{option} {path!s:.200}: not a usable path ({_reason(exc)})") from None
    if too_long:
        raise UsageError(f"{option} {path!s:.200}: the file name is too long")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{option} {path}: the folder {parent} is not writable")
    _can_create(parent, path, option, folder=False)


def _can_create(base: Path, target: Path, option: str, *, folder: bool) -> None:
    """Try to create (and remove) a hidden folder or file in ``base``: a UsageError naming
    ``target`` when the place takes none (read-only, no permission, /proc)."""
    try:
        if folder:
            os.rmdir(tempfile.mkdtemp(prefix=".stereotrack-check-", dir=base))
        else:
            fd, name = tempfile.mkstemp(prefix=".stereotrack-check-", dir=base)
            os.close(fd)
            os.unlink(name)
    except OSError as exc:
        raise UsageError(f"{option} {target}: cannot write in {base} ({_reason(exc)})") from None


def _reason(exc: Exception) -> str:
    return (exc.strerror if isinstance(exc, OSError) else None) or str(exc)


def interactive() -> bool:
    """Whether progress bars are wanted: stderr is a terminal."""
    return sys.stderr.isatty()


def progress(items: Iterable[T], desc: str, unit: str) -> Iterator[T]:
    """``items`` with a progress bar on a terminal, as they are otherwise."""
    if not interactive():
        yield from items
        return
    yield from tqdm(items, unit=unit, desc=desc, leave=False, dynamic_ncols=True)
