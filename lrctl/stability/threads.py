"""One BLAS thread for the certificate's linear algebra.

``verify`` works on small matrices: 8x8 to 58x58 (Lyapunov solves, the eigenvalue re-check
of every solver answer, the levels of Omega, the fixed point). On those, OpenBLAS's worker
threads only wait for work, and its default is one thread per core. Measured on the
default scenario on a 2-core machine: ``lrctl verify`` took 12.8 s of CPU (12.9 s wall)
with OpenBLAS's default threads and 9.6 s (10.0 s wall) with one, with the same numbers.
The limit is set with threadpoolctl for the duration of the call, and restored after it.
"""

from __future__ import annotations

import functools

__all__ = ["one_blas_thread"]


def one_blas_thread(func):
    """Decorate ``func`` so that it runs with the process's BLAS libraries limited to one
    thread (:func:`threadpoolctl.threadpool_limits`), restored on return.

    Parameters
    ----------
    func : callable

    Returns
    -------
    callable
        ``func`` with the same signature and docstring.

    Examples
    --------
    >>> from threadpoolctl import threadpool_info
    >>> @one_blas_thread
    ... def blas_threads():
    ...     return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
    >>> blas_threads() <= {1}
    True
    """
    @functools.wraps(func)
    def limited(*args, **kwargs):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):
            return func(*args, **kwargs)

    return limited
