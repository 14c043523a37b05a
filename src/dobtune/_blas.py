"""One BLAS thread for a block of code: :func:`single_threaded`.

Small-matrix numpy code (the stationary metrics' kernel, :mod:`dobtune.analysis.implementation.
stationary_adjoint`: 13 x 13 solves over 768 nodes) gains nothing from a second BLAS thread and,
on a shared 2-core machine, loses 25-80x waiting for one (docs/implementation.md, "Cost").
Setting OPENBLAS_NUM_THREADS for the whole process would also change the rounding of other numpy
results (a threaded LU sums in another order), so only the block runs on one thread. The control
is threadpoolctl's (the library scikit-learn uses for this): it finds the BLAS copies the process
has loaded (numpy's, scipy's) and sets and restores their thread counts.
"""
from __future__ import annotations

import contextlib

_controller = None


@contextlib.contextmanager
def single_threaded():
    """Run the block with one thread in every loaded BLAS, then restore their counts (the
    libraries are looked up on first use: numpy and scipy must be loaded by then)."""
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    with _controller.limit(limits=1, user_api="blas"):
        yield
