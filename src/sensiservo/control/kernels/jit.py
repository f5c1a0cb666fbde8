"""The compile switch (``sensiservo._jit``, shared with the vision kernels) and the control
kernels' constants."""

from __future__ import annotations

from ..._jit import JIT
from ..._jit import jit as _jit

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
