"""Fuzzy controllers kept on disk once their fast table is built: building a table evaluates the
exact Mamdani centroid at thousands of points and costs a run's start-up more than anything else.

An entry is the pickled :class:`~stereotrack.control.fuzzy.FuzzyController`, keyed by the
SHA-256 of the .fis text, its source name and the source of the modules that build the table,
so an edited file or changed code never finds a stale entry. The folder is
``$STEREOTRACK_CACHE_DIR``, else ``$XDG_CACHE_HOME/stereotrack`` or ``~/.cache/stereotrack``;
where it cannot be written, the table is simply built every time.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from functools import cache
from pathlib import Path

from stereotrack.control import fuzzy
from stereotrack.control.fuzzy import FuzzyController, parse_fis
from stereotrack.control.fuzzy.fis_io import read_fis_text

_SOURCES = ("model.py", "inference.py", "table.py", "controller.py", "fis_io.py")


def cache_dir() -> Path:
    """Where the entries live (see the module docstring)."""
    explicit = os.environ.get("STEREOTRACK_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "stereotrack"


@cache
def _code_version() -> bytes:
    h = hashlib.sha256()
    folder = Path(fuzzy.__file__).parent
    for name in _SOURCES:
        h.update((folder / name).read_bytes())
    return h.digest()


def load_fis_cached(path: Path) -> FuzzyController:
    """``load_fis(path)``, from the cache when this text was built before by this code."""
    text = read_fis_text(path)
    key = hashlib.sha256(_code_version() + str(path).encode() + b"\0" + text.encode()).hexdigest()
    entry = cache_dir() / "fis" / f"{key}.pickle"
    try:
        with open(entry, "rb") as f:
            ctrl = pickle.load(f)
        if isinstance(ctrl, FuzzyController):
            return ctrl
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
        pass
    ctrl = parse_fis(text, str(path))
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        tmp = entry.with_name(f"{entry.name}.{os.getpid()}.tmp")
        tmp.write_bytes(pickle.dumps(ctrl, protocol=pickle.HIGHEST_PROTOCOL))
        tmp.replace(entry)
    except OSError:
        pass
    return ctrl
