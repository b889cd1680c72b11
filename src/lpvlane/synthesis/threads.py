"""One BLAS thread for the many small dense problems of synthesis and re-verification.

Every matrix here is small (4-155 states, LMIs with a few hundred unknowns): OpenBLAS's
threads cannot speed such calls up, but on a busy machine each call waits for its second
thread to be scheduled. Measured on the 2-core machine at load ~2-4 (numpy and scipy each load
their own OpenBLAS, 2 threads by default): ``expm`` of an 8 x 8 matrix 8.8 ms with the default
threads vs 0.012 ms with one; ``eigvals`` of 155 x 155 346 ms vs 6.3 ms; re-verifying
lti_robust.json 3.0 s vs 0.25 s CPU. Processes (reproduce's design workers, suite workers)
give the parallelism instead.
"""

from __future__ import annotations

from contextlib import AbstractContextManager

from threadpoolctl import threadpool_limits


def single_blas_thread() -> AbstractContextManager:
    """Context manager: every loaded BLAS (numpy's and scipy's OpenBLAS) at one thread inside,
    the previous thread counts restored on exit (~1 ms to enter)."""
    return threadpool_limits(limits=1, user_api="blas")
