"""PyBullet, imported with its build banner sent to stderr: stdout is the program's output
(a summary, a CSV piped on), and the banner, printed by the C library at import, is not."""

from __future__ import annotations

import ctypes
import os
import sys


def _quiet_import():
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no stdout to protect
        import pybullet  # here, not at the top: the import is what is redirected

        return pybullet
    try:
        os.dup2(2, 1)
        import pybullet  # here, not at the top: the import is what is redirected

        ctypes.CDLL(None).fflush(None)  # the banner sits in C's buffer: out while fd 1 is stderr
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return pybullet


p = _quiet_import()
