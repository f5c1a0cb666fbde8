"""The compile switch shared by the control and vision kernels: numba when installed (and not
disabled by ``SENSISERVO_NO_JIT=1``), plain Python otherwise. Its own module, so that the
image pipeline's kernels need not import the control laws'."""

from __future__ import annotations

import os

__all__ = ["JIT", "jit"]

try:  # numba is a core dependency; the fallback keeps a broken/missing install usable
    if os.environ.get("SENSISERVO_NO_JIT", "") == "1":
        raise ImportError("disabled by SENSISERVO_NO_JIT=1")
    import numba

    JIT = True

    def jit(f):
        # cache=True: compiled once per machine (into __pycache__), not once per process.
        # No fastmath: results must equal the reference to rounding, in a fixed order.
        # error_model="numpy": 1/0 is inf (as in the NumPy reference), not ZeroDivisionError.
        return numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")(f)

except ImportError:  # pragma: no cover - exercised by the SENSISERVO_NO_JIT=1 test
    JIT = False

    def jit(f):
        return f
