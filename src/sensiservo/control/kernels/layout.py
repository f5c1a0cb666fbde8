"""Named slots of the kernels' float64 result and parameter vectors."""

from __future__ import annotations

import numpy as np


class Layout:
    """Named slots of a kernel's float64 vector (a result row or a parameter vector).

    The one place that says where each quantity lives: the kernels index with the module
    constants derived from it (numba needs plain integers), Python reads results through
    :meth:`view`. ``Layout(twist=6, gain=1)`` puts ``twist`` at 0..5 and ``gain`` at 6.

    >>> lay = Layout(twist=6, gain=1)
    >>> lay.index("gain"), lay.size
    (6, 7)
    >>> lay.view(np.arange(7.0)).gain
    6.0
    """

    def __init__(self, **sizes: int):
        self.slots: dict[str, tuple[int, int]] = {}
        off = 0
        for name, n in sizes.items():
            self.slots[name] = (off, n)
            off += n
        self.size = off

    def index(self, name: str) -> int:
        return self.slots[name][0]

    def view(self, out: np.ndarray) -> "ResultView":
        """Named read access to ``out`` (``(size,)`` or ``(N, size)``, the last axis laid out)."""
        return ResultView(self, out)

    def pack(self, **values) -> np.ndarray:
        """A vector with every slot filled by name (all names required: nothing is guessed)."""
        missing = set(self.slots) - set(values)
        extra = set(values) - set(self.slots)
        if missing or extra:
            raise ValueError(f"Layout.pack: missing {sorted(missing)}, unknown {sorted(extra)}")
        out = np.empty(self.size)
        for name, v in values.items():
            i, n = self.slots[name]
            out[i : i + n] = v
        return out


class ResultView:
    """Attribute access to a kernel result: a size-1 slot is a float (or an ``(N,)`` column
    for a batch), a longer slot a view ``(n,)`` (or ``(N, n)``)."""

    __slots__ = ("_layout", "_out")

    def __init__(self, layout: Layout, out: np.ndarray):
        self._layout = layout
        self._out = out

    def __getattr__(self, name: str):
        try:
            i, n = self._layout.slots[name]
        except KeyError:
            raise AttributeError(name) from None
        if n == 1:
            v = self._out[..., i]
            return float(v) if np.ndim(v) == 0 else v
        return self._out[..., i : i + n]


#: one proposed step's result (``proposed_step``): the limited twist; ``w`` after the monitor;
#: ``v_caw``, ``v_cap``; ``S_w`` of the first area; the effective ``lambda_w T_c``; ``|v_caw|``
#: before the monitor; the limit scale; converged flag; max |error| per group; the condition
#: numbers of L_lw, L_xv, L_xsv; status.
PROPOSED = Layout(twist=6, w=3, v_caw=3, v_cap=3, s_w=1, gain=1, n_caw=1, scale=1, converged=1,
                  e_point=1, e_angle=1, e_rho=1, e_area=1, cond=3, status=1)
#: one IBVS step's result (``ibvs_step``)
IBVS = Layout(twist=6, scale=1, converged=1, e_point=1, cond=1, status=1)
#: the proposed kernel's parameters (``PartiallyDecoupledIBVS.kernel_params``)
PROPOSED_PARAMS = Layout(gain_w=1, gain_v=1, monitor=1, sign=1, max_t=1, max_r=1,
                         t_angle=1, t_point=1, t_area=1, max_cond=1, undirected=1, derotate=1, per_axis=1)

# integer slots for the compiled code (numba freezes module-level ints as constants)
P_TWIST, P_W, P_VCAW, P_VCAP, P_SW, P_GAIN, P_NCAW, P_SCALE, P_CONV = (PROPOSED.index(f) for f in ("twist", "w", "v_caw", "v_cap", "s_w", "gain", "n_caw", "scale", "converged"))
P_EPOINT, P_EANGLE, P_ERHO, P_EAREA, P_COND, P_STATUS = (PROPOSED.index(f) for f in ("e_point", "e_angle", "e_rho", "e_area", "cond", "status"))
P_OUT = PROPOSED.size
I_TWIST, I_SCALE, I_CONV, I_EPOINT, I_COND, I_STATUS = (IBVS.index(f) for f in ("twist", "scale", "converged", "e_point", "cond", "status"))
I_OUT = IBVS.size
K_GAIN_W, K_GAIN_V, K_MONITOR, K_SIGN, K_MAX_T, K_MAX_R, K_T_ANGLE, K_T_POINT, K_T_AREA, K_MAX_COND = (
    PROPOSED_PARAMS.index(f) for f in ("gain_w", "gain_v", "monitor", "sign", "max_t", "max_r", "t_angle", "t_point", "t_area", "max_cond"))
K_UNDIRECTED, K_DEROTATE, K_PER_AXIS = (PROPOSED_PARAMS.index(f) for f in ("undirected", "derotate", "per_axis"))
