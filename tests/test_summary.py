"""RunSummary (sim.summary): the same summary from the single loop and the batched engine, and
its fields against geometry and the paper's step count."""

import math

import numpy as np
import pytest
from spatialmath import SE3

from sensiservo.control import ClassicalIBVS, PartiallyDecoupledIBVS, TriangulationDepthEstimator
from sensiservo.sim import RectangleTarget, offset_pose
from sensiservo.sim.batch import run_batch
from sensiservo.sim.campaign import CSV_FIELDS
from sensiservo.sim.envelope import Envelope
from sensiservo.sim.loop import ExactSensor, IdealMover, LoopResult, run_loop
from sensiservo.sim.scenario import paper_desired_pose
from sensiservo.sim.summary import RunSummary
from sensiservo.vision import Camera

TARGET = RectangleTarget()
T_DES = paper_desired_pose(TARGET)


@pytest.mark.parametrize("law", [PartiallyDecoupledIBVS(monitor_limit=0.003), ClassicalIBVS()], ids=["proposed", "ibvs"])
def test_loop_and_batch_give_the_same_summary(rng, law):
    """Scenes that converge, one that loses the target at once (never moved), noise and
    hand-eye errors: the two producers agree field by field."""
    T0s = [offset_pose(T_DES, (400, 0, 0, 0, 0, 0))] + [Envelope().sample(rng, TARGET, T_DES)[1] for _ in range(8)]
    he = [None] * 5 + [SE3.Rt(SE3.EulerVec(np.radians(rng.uniform(-1, 1, 3))).R, rng.uniform(-3e-3, 3e-3, 3)) for _ in range(4)]
    seeds = list(range(40, 40 + len(T0s)))
    b = run_batch(law, TARGET, T_DES, T0s, noise_px=0.4, seeds=seeds, hand_eye_error=he)
    got = []
    for i, T0 in enumerate(T0s):
        sensor = ExactSensor(Camera.Example(), 0.4, np.random.default_rng(seeds[i]))
        r = run_loop(law, TARGET, T_DES, T0, sensor, IdealMover(he[i]), TriangulationDepthEstimator())
        a, c = RunSummary.from_loop(r, T_DES), RunSummary.from_batch(b, i, T_DES)
        for f in ("converged", "steps", "stop_reason", "features_lost", "monitor_steps"):
            assert getattr(a, f) == getattr(c, f), (i, f)
        np.testing.assert_allclose(a.final_error, c.final_error, atol=1e-7, rtol=0)
        assert a.min_border_px == pytest.approx(c.min_border_px, abs=1e-8)
        got.append(a)
    assert got[0].features_lost and got[0].steps == 0  # lost before any motion: no active step counted
    assert sum(s.converged for s in got) >= 5
    if isinstance(law, PartiallyDecoupledIBVS):
        assert sum(s.monitor_steps for s in got) > 0


def test_fields_against_geometry_and_the_paper_step_count():
    # the last pose 3 mm right, 4 mm forward and rolled 2 deg from the desired one
    T_last = T_DES * SE3.Trans(0.003, 0.0, 0.004) * SE3.Rz(math.radians(2.0))
    r = LoopResult(converged=True, steps=12, reason="converged", pose_matrices=[(T_DES * SE3.Trans(0, 0, -0.3)).A, T_DES.A, T_last.A])
    s = RunSummary.from_loop(r, T_DES)
    assert s.steps == 13  # 12 servo steps + the active one: the paper's 13 for the proposed law (§IV-B)
    np.testing.assert_allclose(s.final_error, [3.0, 0.0, 4.0, 0.0, 0.0, 2.0], atol=1e-9)
    assert s.final_pos_err_mm == pytest.approx(5.0) and s.final_rot_err_deg == pytest.approx(2.0)
    # with a camera 100 mm ahead of the end-effector, the end-effector's error: the roll about the
    # camera axis swings the end-effector sideways by 100 mm * sin(2 deg), half that in depth
    T_ec = SE3.Trans(0, 0, 0.1)
    e = RunSummary.from_loop(r, T_DES, T_ec).final_error
    d = 0.1 * np.array([0.0, 0.0, 1.0])
    expected = 1e3 * (np.array([0.003, 0.0, 0.004]) + d - SE3.Rz(math.radians(2.0)).R @ d)
    np.testing.assert_allclose(e[:3], expected, atol=1e-9)
    # the mover refused the start pose: nothing moved, no error to measure
    refused = RunSummary.from_loop(LoopResult(converged=False, steps=0, reason="motion_refused: unreachable"), T_DES)
    assert refused.steps == 0 and not refused.converged and all(math.isnan(v) for v in refused.final_error)


def test_the_rows_outcome_columns_are_the_summary_fields():
    s = RunSummary(True, 5, "converged", (1.0, 2.0, 2.0, 0.0, 3.0, 4.0), 80.0, False, 1)
    row = s.row()
    assert list(row) == list(RunSummary.columns())
    cols = list(CSV_FIELDS)
    assert cols[cols.index("converged") : cols.index("converged") + len(row)] == list(row)
    assert row["final_pos_err_mm"] == 3.0 and row["final_rot_err_deg"] == 5.0 and row["err_ry_deg"] == 3.0
