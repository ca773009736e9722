"""trajectory.csv rows formatted by compiled code, byte for byte what
:class:`stereotrack.sim.results.CsvStream` writes (``%.12g`` floats, ``%d`` integer columns).

Python's ``%`` formatting would cost a model-world run more than the simulation itself. A float
is formatted exactly here: with 10^k (k ≤ 22, exact in binary) the product |x|·10^k that has 12
digits before the point is split into its rounded value and its exact error (Dekker's
TwoProduct), which decides the correctly rounded 12-digit integer (ties to even, as CPython's
conversion). Rows holding a magnitude outside [1e-11, 1e12) (other than 0, inf, NaN), where
that product is not exact, are formatted by Python instead.
"""

from __future__ import annotations

import math
import os
from typing import BinaryIO

import numpy as np
from numba import njit

from stereotrack.sim.results import COLUMNS, TRAJECTORY

_INTEGER = np.array([c.integer for c in TRAJECTORY])
_PYTHON_ROW = ",".join("%d" if c.integer else "%.12g" for c in TRAJECTORY) + "\n"
_POW10 = np.array([10.0**k for k in range(23)])
_SPLIT = 134217729.0  # Veltkamp's constant 2**27 + 1
_MAX_CHARS = 24  # one value and its separator at most
_ONE, _TEN = np.uint64(1), np.uint64(10)
_E11, _E12 = np.uint64(10**11), np.uint64(10**12)


@njit(cache=True, _nrt=False)  # (no arrays made: no reference counting at every call)
def _two_product(a, b):
    """(a·b rounded, its exact error) without fma: Dekker's product with Veltkamp's split."""
    prod = a * b
    t = _SPLIT * a
    ah = t - (t - a)
    al = a - ah
    t = _SPLIT * b
    bh = t - (t - b)
    bl = b - bh
    err = ((ah * bh - prod) + ah * bl + al * bh) + al * bl
    return prod, err


@njit(cache=True, _nrt=False)
def _put3(buf, pos, a, b, c):
    buf[pos], buf[pos + 1], buf[pos + 2] = a, b, c
    return pos + 3


@njit(cache=True, _nrt=False)
def _format_g12(buf, pos, x, digits):
    """Append ``'%.12g' % x`` at ``pos`` (``digits``: 12 bytes of scratch); returns the new
    position, or −1 where this cannot be done exactly (then Python formats the row)."""
    if x != x:
        return _put3(buf, pos, 110, 97, 110)  # "nan"
    if np.signbit(x):
        buf[pos] = 45  # '-'
        pos += 1
        x = -x
    if x == np.inf:
        return _put3(buf, pos, 105, 110, 102)  # "inf"
    if x == 0.0:
        buf[pos] = 48
        return pos + 1
    if not (1e-11 <= x < 1e12):
        return -1
    k = 11 - math.floor((math.frexp(x)[1] - 1) * 0.30102999566398120)  # ±1 of log10
    prod, err, found = 0.0, 0.0, False
    for _ in range(3):  # log10's estimate can be off by one either way
        if k < 0 or k > 22:
            return -1
        prod, err = _two_product(x, _POW10[k])
        if prod < 1e11:
            k += 1
        elif prod >= 1e12:
            k -= 1
        else:
            found = True
            break
    if not found:
        return -1
    f = np.floor(prod)
    frac = prod - f  # exact
    n = np.uint64(f)  # unsigned: the digit arithmetic below needs no sign corrections
    if frac > 0.5 or (frac == 0.5 and (err > 0.0 or (err == 0.0 and n & _ONE))):
        n += _ONE
    exp10 = 11 - k  # decimal exponent of the leading digit
    if n == _E12:
        n = _E11
        exp10 += 1
    for i in range(11, -1, -1):
        q = n // _TEN
        digits[i] = 48 + (n - q * _TEN)
        n = q
    last = 11
    while last > 0 and digits[last] == 48:  # %g drops trailing zeros
        last -= 1
    if -4 <= exp10 < 12:
        if exp10 < 0:
            buf[pos], buf[pos + 1] = 48, 46  # "0."
            pos += 2
            for _ in range(-exp10 - 1):
                buf[pos] = 48
                pos += 1
            for i in range(last + 1):
                buf[pos] = digits[i]
                pos += 1
        else:
            for i in range(max(last, exp10) + 1):
                if i == exp10 + 1:
                    buf[pos] = 46
                    pos += 1
                buf[pos] = digits[i]
                pos += 1
        return pos
    buf[pos] = digits[0]
    pos += 1
    if last > 0:
        buf[pos] = 46
        pos += 1
        for i in range(1, last + 1):
            buf[pos] = digits[i]
            pos += 1
    buf[pos] = 101  # 'e'
    buf[pos + 1] = 45 if exp10 < 0 else 43
    pos += 2
    e = -exp10 if exp10 < 0 else exp10
    if e >= 100:
        buf[pos] = 48 + e // 100
        pos += 1
    buf[pos] = 48 + (e // 10) % 10
    buf[pos + 1] = 48 + e % 10
    return pos + 2


@njit(cache=True)
def format_rows(rows, integer):
    """The rows as CSV bytes: (buffer, end offset of each row, rows Python must format)."""
    n, m = rows.shape
    buf = np.empty(n * m * _MAX_CHARS + 1, np.uint8)
    ends = np.empty(n, np.int64)
    fallback = np.zeros(n, np.bool_)
    digits = np.empty(12, np.uint8)
    pos = 0
    for r in range(n):
        start = pos
        for c in range(m):
            if c:
                buf[pos] = 44  # ','
                pos += 1
            x = rows[r, c]
            if integer[c]:
                v = np.int64(x)
                if v < 0:
                    buf[pos] = 45
                    pos += 1
                    v = -v
                width = 1
                while v >= 10**width:
                    width += 1
                for i in range(width - 1, -1, -1):
                    buf[pos + i] = 48 + v % 10
                    v //= 10
                pos += width
            else:
                q = _format_g12(buf, pos, x, digits)
                if q < 0:
                    fallback[r] = True
                    break
                pos = q
        if fallback[r]:
            pos = start
        else:
            buf[pos] = 10
            pos += 1
        ends[r] = pos
    return buf, ends, fallback


def header() -> bytes:
    """trajectory.csv's header line."""
    return (",".join(COLUMNS) + "\n").encode("ascii")


def encode(rows: np.ndarray) -> bytes:
    """The rows (n × columns, COLUMNS order) as trajectory.csv lines."""
    rows = np.ascontiguousarray(rows, dtype=float)
    buf, ends, fallback = format_rows(rows, _INTEGER)
    if not fallback.any():
        return buf[: ends[-1] if len(ends) else 0].tobytes()
    out, start = [], 0
    for r in range(len(rows)):
        if fallback[r]:
            out.append((_PYTHON_ROW % tuple(rows[r].tolist())).encode("ascii"))
        else:
            out.append(buf[start : ends[r]].tobytes())
        start = ends[r]
    return b"".join(out)


def write_rows(f: BinaryIO, rows: np.ndarray, header_first: bool) -> None:
    """Append rows to an open trajectory.csv (the header first if asked), then flush.

    Whole rows only: if the write fails (a full disk, a file-size limit), the file is cut back
    to where it was, so what is on disk stays a valid CSV prefix, and the OSError is raised.
    ``f`` is best an unbuffered file (``open(path, "wb", buffering=0)``): nothing is then left
    in a buffer to be written, torn, when it is closed."""
    data = memoryview((header() if header_first else b"") + encode(rows))
    start = f.tell()
    try:
        done = 0
        while done < len(data):
            done += f.write(data[done:]) or 0
        f.flush()
    except OSError as exc:
        _keep_whole_rows(f, start, data)
        raise OSError(exc.errno, exc.strerror, getattr(f, "name", None)) from None


def _keep_whole_rows(f: BinaryIO, start: int, data: memoryview) -> None:
    """After a failed write at ``start``: as many whole rows of ``data`` as still fit, and the
    file cut after the last of them."""
    os.ftruncate(f.fileno(), start)
    f.seek(start)
    end = start
    for line in bytes(data).splitlines(keepends=True):
        try:
            done = 0
            while done < len(line):
                done += f.write(line[done:]) or 0
        except OSError:
            break
        end += len(line)
    os.ftruncate(f.fileno(), end)
    f.seek(end)
