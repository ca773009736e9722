"""The control laws and the model world as compiled lane kernels (numba): :mod:`.laws` (the lane
layout, the per-lane laws and the model world's whole loop over lanes, in one file for numba's
cache), :mod:`.pack` (parameter classes into a lane's row), :mod:`.lanes` (configurations into
lanes; the kernel driven block by block), :mod:`.single` (the laws with one lane for the Python
loop), :mod:`.csv` (trajectory rows formatted by compiled code)."""
