"""The compile switch: numba when installed (and not disabled), plain Python otherwise."""

from __future__ import annotations

import os

try:  # numba is a core dependency; the fallback keeps a broken/missing install usable
    if os.environ.get("SENSISERVO_NO_JIT", "") == "1":
        raise ImportError("disabled by SENSISERVO_NO_JIT=1")
    import numba

    JIT = True

    def _jit(f):
        # cache=True: compiled once per machine (into __pycache__), not once per process.
        # No fastmath: results must equal the reference to rounding, in a fixed order.
        # error_model="numpy": 1/0 is inf (as in the NumPy reference), not ZeroDivisionError.
        return numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")(f)

except ImportError:  # pragma: no cover - exercised by the SENSISERVO_NO_JIT=1 test
    JIT = False

    def _jit(f):
        return f


# Largest condition number of A solved here through A^T A: the Gram matrix squares it, so at
# 1e4 the result is good to ~1e-8 relative (measured, tests/test_kernels.py); above, the laws'
# reference path (eigh of the Gram matrix up to 1e6, SVD beyond) answers. Typical values in
# servoing are 4-12 (proposed) and 10-100 (IBVS).
MAX_COND = 1e4

def use_kernel(engine: str) -> bool:
    """Whether an object with this ``engine`` setting runs its kernel: ``"kernel"`` always,
    ``"auto"`` when numba compiled it, ``"reference"`` never; anything else is a ValueError."""
    if engine == "auto":
        return JIT
    if engine in ("kernel", "reference"):
        return engine == "kernel"
    raise ValueError(f"engine must be 'auto', 'kernel' or 'reference', got {engine!r}")


STATUS_OK = 0.0  # solved here
STATUS_ILL = 1.0  # a Gram matrix is singular or too ill-conditioned: use the SVD path
STATUS_BAD_INPUT = 2.0  # a depth is not finite and > 0, or the result is not finite
