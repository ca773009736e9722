"""The control laws and the model world as compiled lane kernels (numba): :mod:`.laws` (the
per-lane laws), :mod:`.kernel` (the model world's whole loop over lanes), :mod:`.lanes` (packing
configurations into lanes and driving the kernel), :mod:`.single` (the laws with one lane for
the Python loop), :mod:`.csv` (trajectory rows formatted by compiled code)."""
