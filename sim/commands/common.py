"""What several commands share: output folders that are never overwritten, progress bars."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TypeVar

from tqdm import tqdm

from stereotrack.sim.errors import UsageError

T = TypeVar("T")


def refuse_existing_run(out: Path, option: str = "--out") -> None:
    """Refuse an output folder that already holds a run (nothing is ever overwritten)."""
    for name in ("trajectory.csv", "summary.json", "step.csv"):
        if (out / name).exists():
            unfinished = name == "trajectory.csv" and not (out / "summary.json").exists()
            what = "an unfinished run (no summary.json)" if unfinished else f"a run ({name})"
            raise UsageError(
                f"{option} {out}: already holds {what}; choose another folder, or remove "
                f"this one to run into it again (rm -r {out})"
            )
    if out.exists() and not out.is_dir():
        raise UsageError(f"{option} {out}: exists and is not a folder")


def check_output_file(path: Path, option: str = "--out") -> None:
    """Refuse an output file path that cannot be written, before any work: its folder must
    exist and be writable, and the path must not be a folder."""
    parent = path.parent
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a folder; give a file name")
    if not parent.exists():
        raise UsageError(f"{option} {path}: the folder {parent} does not exist")
    if not parent.is_dir():
        raise UsageError(f"{option} {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{option} {path}: the folder {parent} is not writable")


def interactive() -> bool:
    """Whether progress bars are wanted: stderr is a terminal."""
    return sys.stderr.isatty()


def progress(items: Iterable[T], desc: str, unit: str) -> Iterator[T]:
    """``items`` with a progress bar on a terminal, as they are otherwise."""
    if not interactive():
        yield from items
        return
    yield from tqdm(items, unit=unit, desc=desc, leave=False, dynamic_ncols=True)
