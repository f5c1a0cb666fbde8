"""Compiled control steps: the proposed law and classical IBVS for one scene or N at once.

The reference laws (:mod:`.proposed`, :mod:`.ibvs`) build interaction matrices with NumPy
and pseudo-invert them by SVD / batched ``eigh``: clear, general, ~200 us a step, most of
it NumPy call overhead on 4x3 arrays. Here the *same mathematics* runs as scalar loops,
compiled by numba when it is installed:

- no matrix is formed: every pseudo-inverse is of a tall matrix ``A`` with full column
  rank, ``A^+ b = (A^T A)^-1 A^T b``, so only the Gram matrix ``A^T A`` (3x3 or 6x6) and
  ``A^T b`` are accumulated, feature by feature;
- a 3x3 Gram matrix (the proposed law's L_lw, L_xv, L_xsv) is solved in closed form
  (:func:`solve3`: eigenvalues of the characteristic cubic for the condition number, the
  adjugate for the solve); the 6x6 one of a single IBVS step is diagonalised by cyclic
  Jacobi (:func:`sym_eig`, which gives the exact condition number its diagnostics report),
  a batch's normal equations are solved in closed form (Cholesky, one correction from the
  rows' residual, a condition bound: ``ibvs_step_batch``). A matrix whose condition exceeds ``max_cond`` (forming ``A^T A``
  squares it) is *not* solved here: the step reports ``STATUS_ILL`` and the caller takes the
  reference SVD path (``tests/test_kernels.py`` checks both paths agree where both apply);
- one scene of a batch is computed by exactly the code of a single step (bit-for-bit,
  tested) for the proposed law: its single step is its batch kernel on a batch of one
  (IBVS's batch kernel agrees with the reference to ~1e-14, tested), whose scene loop indexes every array through the scene
  (no per-scene slice, call or allocation: numba updates an array's reference count,
  atomically, for each: with two small allocations, a quarter of the step).

Without numba (or with ``SENSISERVO_NO_JIT=1``) the same functions run as plain Python:
correct, slow; the laws then keep their NumPy reference path (:data:`JIT` tells which).

Results and parameters are float64 vectors laid out by :class:`Layout` (:data:`PROPOSED`,
:data:`IBVS`, :data:`PROPOSED_PARAMS`); read them by name through ``Layout.view``.

Every feature formula here is a small scalar helper citing its equation and naming its
NumPy twin (``_point_rows`` <-> ``features.point.point_rows``, ``_distance_row`` <->
``features.distance.distance_rows``, ...); docs/control.md has the table of which test
holds each pair equal.
"""

from .jit import JIT, MAX_COND, STATUS_BAD_INPUT, STATUS_ILL, STATUS_OK, use_kernel
from .laws import ibvs_step, ibvs_step_batch, proposed_step, proposed_step_batch
from .layout import IBVS, PROPOSED, PROPOSED_PARAMS, Layout, ResultView
from .linalg import _givens_row, _gram_solve, _limit, _triangular_cond, _wrap, solve3, sym_eig
from .poses import polish_poses_batch, refine_homographies_batch, reprojection_rms_batch, rotation_exp_batch
from .rows import _angle_mean, _distance_row, _line_error, _lw_row, _point_rotation_rates, _point_rows, _xv_transpose
from .triangulation import T_INFORMATIVE, T_UNINFORMATIVE, _ray_line_depth, triangulation_update, triangulation_update_batch

__all__ = [
    "JIT",
    "use_kernel",
    "STATUS_OK",
    "STATUS_ILL",
    "STATUS_BAD_INPUT",
    "sym_eig",
    "solve3",
    "proposed_step",
    "proposed_step_batch",
    "ibvs_step",
    "ibvs_step_batch",
    "refine_homographies_batch",
    "polish_poses_batch",
    "reprojection_rms_batch",
    "rotation_exp_batch",
    "triangulation_update",
    "triangulation_update_batch",
    "MAX_COND",
    "Layout",
    "ResultView",
    "PROPOSED",
    "IBVS",
    "PROPOSED_PARAMS",
]
