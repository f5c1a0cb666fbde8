"""Deferred diagnostics (control.base.StepDiagnostics.deferred): the compiled steps build their
diagnostics from the kernel's output row on first access. Each field must equal what an eager
reading of that row gives (the kernel called directly, its row read by name), in whatever order
the fields are read, and must not change when the law's settings change after the step;
pickling gives the plain values. test_kernels.py checks the same steps against the NumPy
reference laws."""

import pickle

import numpy as np
import pytest
from test_kernels import assert_same_step, both, scene

from sensiservo.control import ClassicalIBVS, PartiallyDecoupledIBVS, StepDiagnostics, StepLimits, kernels
from sensiservo.control.base import MatrixReport
from sensiservo.features import FeatureSet

FIELDS = ("errors", "matrices", "parts", "gain_rotation", "monitor", "limited", "limit_scale", "notes")


def eager_proposed(law, cur, des, dep):
    """The diagnostics read at once from a direct kernel call, slot by slot."""
    out, sw = np.empty(kernels.PROPOSED.size), np.empty(len(cur.areas))
    kernels.proposed_step(cur.points, cur.oriented_lines, des.points, des.oriented_lines, des.oriented_line_cs, des.area_values(), dep.points, dep.lines_z0,
                          law.areas_array(cur.areas), law.kernel_params(), out, sw)
    r = kernels.PROPOSED.view(out)
    n, m, k = cur.n_points, cur.n_lines, len(cur.areas)
    converged = r.converged != 0.0
    limited = not converged and r.scale < 1.0
    monitor = []
    if r.gain < law.gain_rotation:
        monitor = [f"|v_caw| = {1e3 * r.n_caw:.1f} mm > {1e3 * law.monitor_limit:.1f} mm: lambda_w T_c reduced from {law.gain_rotation:.3g} to {r.gain:.3g}"]
    return r.twist.copy(), converged, StepDiagnostics(
        errors={"point": r.e_point, "angle": r.e_angle, "rho": r.e_rho, "area": r.e_area},
        matrices={"L_lw": MatrixReport((m, 3), 3, r.cond[0]), "L_xv": MatrixReport((2 * n, 3), 3, r.cond[1]), "L_xsv": MatrixReport((2 * n + k, 3), 3, r.cond[2])},
        parts={"w": r.w.copy(), "v_cap": r.v_cap.copy(), "v_caw": r.v_caw.copy(), "S_w": sw},
        gain_rotation=r.gain, monitor=monitor, limited=limited, limit_scale=r.scale if not converged else 1.0,
        notes=[f"step scaled by {r.scale:.3f} to respect the per-axis limits"] if limited else [],
    )


def assert_fields_equal(lazy, eager, order):
    for f in order:
        a, b = getattr(lazy, f), getattr(eager, f)
        assert type(a) is type(b), f
        if f == "parts":
            assert a.keys() == b.keys()
            for key in a:
                np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        elif f == "matrices":
            assert a == b and all(type(x.cond) is float for x in a.values())
        else:
            assert a == b, f


@pytest.mark.parametrize("kw", [{}, {"monitor_limit": 0.002}, {"limits": StepLimits(np.radians(0.5), 0.005)}, {"limits": None, "monitor_limit": None}])
def test_deferred_proposed_diagnostics_equal_an_eager_reading(rng, kw):
    law = PartiallyDecoupledIBVS(**kw)
    law.engine = "kernel"
    seen = {"monitor": 0, "limited": 0}
    for _ in range(60):
        cur, des, dep = scene(rng)
        res = law.step(cur, des, dep)
        assert res.diagnostics._source is not None  # the deferred path was taken
        twist, converged, eager = eager_proposed(law, cur, des, dep)
        np.testing.assert_array_equal(res.twist, twist)
        assert res.converged is bool(converged)
        assert_fields_equal(res.diagnostics, eager, rng.permutation(FIELDS))
        seen["monitor"] += bool(eager.monitor)
        seen["limited"] += eager.limited
    if kw.get("monitor_limit") == 0.002:
        assert seen["monitor"] > 40
    if kw.get("limits") is not None and kw["limits"].max_translation_m < 0.1:
        assert seen["limited"] > 40


def test_deferred_diagnostics_keep_the_step_s_settings_and_pickle(rng):
    law = PartiallyDecoupledIBVS(monitor_limit=0.002)
    for _ in range(20):
        cur, des, dep = scene(rng)
        ref, fast = both(law, cur, des, dep)  # fast is read below, after the settings change
        if ref.diagnostics.monitor:
            break
    assert ref.diagnostics.monitor
    law.gain_rotation, law.monitor_limit = 0.1, 1.0  # after the step: must not alter its notes
    assert_same_step(ref, fast)
    back = pickle.loads(pickle.dumps(fast))
    assert back.diagnostics._source is None  # plain values
    assert_fields_equal(back.diagnostics, fast.diagnostics, FIELDS)
    fast.diagnostics.notes.append("kept")  # a field once read is an ordinary attribute
    assert fast.diagnostics.notes[-1] == "kept"
    assert "gain_rotation=" in repr(fast.diagnostics)


def test_deferred_ibvs_diagnostics_equal_an_eager_reading(rng):
    law = ClassicalIBVS(limits=StepLimits(np.radians(0.5), 0.005))
    law.engine = "kernel"
    for i in range(60):
        cur, des, dep = scene(rng)
        if i % 2:  # points only (ViSP's case: the other error groups are 0), or with lines and areas
            cur, des = FeatureSet(points=cur.points), FeatureSet(points=des.points)
        res = law.step(cur, des, dep)
        assert res.diagnostics._source is not None
        out = np.empty(kernels.IBVS.size)
        kernels.ibvs_step(cur.points, des.points, dep.points, *law.kernel_params(), out)
        r = kernels.IBVS.view(out)
        errors = cur.error(des).max_abs() if i % 2 == 0 else {"point": r.e_point, "angle": 0.0, "rho": 0.0, "area": 0.0}
        limited = not r.converged and r.scale < 1.0
        eager = StepDiagnostics(errors=errors, matrices={"L_x": MatrixReport((8, 6), 6, r.cond)}, limited=limited,
                                limit_scale=1.0 if r.converged else r.scale, notes=[f"step scaled by {r.scale:.3f} to respect the per-axis limits"] if limited else [])
        np.testing.assert_array_equal(res.twist, r.twist)
        assert_fields_equal(res.diagnostics, eager, rng.permutation(FIELDS))
