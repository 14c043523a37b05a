"""The thread count of the OpenBLAS copies loaded in this process (numpy's and scipy's), set for a
block of code: :func:`single_threaded`.

Small-matrix numpy code (the stationary metrics' kernel, :mod:`dobtune.analysis.implementation.
stationary_adjoint`: 13 x 13 solves over 768 nodes) gains nothing from a second BLAS thread and,
on a shared 2-core machine, loses 25-80x waiting for one (docs/implementation.md, "Cost").
Setting OPENBLAS_NUM_THREADS for the whole process would also change the rounding of every
other numpy result (a threaded LU sums in another order), so only the block runs on one thread.
The control is OpenBLAS's own ``*_set_num_threads``, looked up in the libraries the process
has loaded (as threadpoolctl does); without OpenBLAS it does nothing.
"""
from __future__ import annotations

import contextlib
import ctypes
import os

#: (set, get) symbol pairs of OpenBLAS builds: scipy-openblas's 64-bit and 32-bit interfaces, plain
_SYMBOLS = (("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
            ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
            ("openblas_set_num_threads64_", "openblas_get_num_threads64_"),
            ("openblas_set_num_threads", "openblas_get_num_threads"))
_controls = None


def _loaded_openblas():
    """[(set, get)] of every OpenBLAS library mapped into this process."""
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            paths = sorted({line.split()[-1] for line in fh if "openblas" in line.rsplit("/", 1)[-1].lower()})
    except OSError:  # not Linux: no control, the block runs as it would
        return []
    out = []
    for path in paths:
        if not os.path.isabs(path):
            continue
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for set_name, get_name in _SYMBOLS:
            if hasattr(lib, set_name) and hasattr(lib, get_name):
                out.append((getattr(lib, set_name), getattr(lib, get_name)))
                break
    return out


@contextlib.contextmanager
def single_threaded():
    """Run the block with one OpenBLAS thread in every loaded copy, then restore their counts.
    The libraries are looked up on first use (numpy and scipy must be loaded by then)."""
    global _controls
    if _controls is None:
        _controls = _loaded_openblas()
    saved = [get() for _, get in _controls]
    for set_threads, _ in _controls:
        set_threads(1)
    try:
        yield
    finally:
        for (set_threads, _), n in zip(_controls, saved):
            set_threads(n)
