"""OpenBLAS held to one thread while the identification and the fits run (restored after).

Their matrices are small (a run's regressor is 5500 x 90): a second thread gains nothing,
and on a machine whose cores are busy OpenBLAS's spinning threads made one QR 60x slower
(0.73 s instead of 0.012 s). The one implementation, used by ``pilot_models.fit`` and
``sessions.report``.
"""

from __future__ import annotations

import contextlib


@contextlib.contextmanager
def one_blas_thread():
    """OpenBLAS held to one thread while a fit runs (restored after): its matrices are
    small and tall (5500 x 9), a second thread only fights for the core (an SVD took 25 ms
    instead of 1 here). scipy's OpenBLAS is loaded first (a limit holds only the libraries
    loaded when it is set; the fits import scipy lazily). Through threadpoolctl when it is
    installed, else through the libraries' own ``*_set_num_threads`` (Linux)."""
    import scipy.linalg  # noqa: F401
    import scipy.optimize  # noqa: F401

    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        threadpool_limits = None
    if threadpool_limits is not None:
        with threadpool_limits(limits=1, user_api="blas"):
            yield
        return
    import ctypes

    held = []
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as fh:
            libs = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower()
                           and ln.split()[-1].startswith("/")})
    except OSError:
        libs = []
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for pre, suf in (("scipy_openblas", "64_"), ("scipy_openblas", ""),
                         ("openblas", "64_"), ("openblas", "")):
            get = getattr(lib, f"{pre}_get_num_threads{suf}", None)
            put = getattr(lib, f"{pre}_set_num_threads{suf}", None)
            if get is not None and put is not None:
                held.append((put, int(get())))
                put(1)
                break
    try:
        yield
    finally:
        for put, n in held:
            put(n)
