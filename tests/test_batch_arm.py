"""The compiled arm (robot.kinematics, robot.batch_arm, sim.batch_movers) against the reference:
roboticstoolbox's DH model and LM search (PoseCommandArm, ArmMover(compiled=False))."""

from __future__ import annotations

import numpy as np
import pytest
from spatialmath import SE3

from sensiservo.robot import BatchArm, CompiledArm, JointLimitError, PoseCommandArm, PoseNoise, paper_setup, up6
from sensiservo.robot.kinematics import IK_OK, IK_UNREACHABLE
from sensiservo.sim.campaign.config import CampaignConfig
from sensiservo.sim.campaign.engines import run_trial_batch
from sensiservo.sim.campaign.rows import summary_row
from sensiservo.sim.campaign.trials import TrialBatch, make_trial, trial_scenario
from sensiservo.sim.envelope import Envelope
from sensiservo.sim.experiment import run_method
from sensiservo.sim.summary import RunSummary

DEG = np.pi / 180


@pytest.fixture(scope="module")
def setup():
    return paper_setup()


def _random_q(rng, chain, k, margin_deg=10.0):
    lo, hi = chain.qlim[0] + margin_deg * DEG, chain.qlim[1] - margin_deg * DEG
    return rng.uniform(lo, hi, (k, chain.n))


def test_fkine_equals_roboticstoolbox(rng):
    chain = up6()
    q = _random_q(rng, chain, 50, 0.0)
    ref = np.stack([chain.to_rtb().fkine(v).A for v in q])
    np.testing.assert_allclose(chain.fkine_array(q), ref, atol=1e-14)
    np.testing.assert_allclose(chain.fkine(q[0]).A, ref[0], atol=1e-14)


def test_closed_form_ik_reaches_and_is_the_nearest(rng):
    """Every solution reaches the pose (roboticstoolbox's fkine); the one returned is no farther
    from the seed than the joints the pose came from, and is those joints for a nearby seed."""
    chain = up6()
    rt = chain.to_rtb()
    q = _random_q(rng, chain, 300, 5.0)
    T = chain.fkine_array(q)
    seed = q + rng.normal(0.0, 0.01, q.shape)
    got, status = chain.ik_nearest(T, seed)
    assert np.all(status != IK_UNREACHABLE)
    for k in range(0, 300, 15):
        np.testing.assert_allclose(rt.fkine(got[k]).A, T[k], atol=1e-10)
    far = np.max(np.abs(got - seed), axis=1)
    assert np.all(far <= np.max(np.abs(q - seed), axis=1) + 1e-9)
    same = np.max(np.abs(got - q), axis=1) < 1e-9
    assert same.mean() > 0.95  # the rest: another branch as near the seed (a wrist near B = 0)
    # a pose beyond the reach
    T_far = T[:1].copy()
    T_far[0, :3, 3] = (3.0, 0.0, 0.5)
    assert chain.ik_nearest(T_far, seed[:1])[1][0] == IK_UNREACHABLE


def test_ik_rejects_other_dh_families():
    chain = up6()
    dh = chain.dh.copy()
    dh[4, 2] = np.pi / 2  # another wrist
    from sensiservo.robot import DHChain

    with pytest.raises(ValueError, match="UP6"):
        DHChain(dh, chain.qlim).ik_nearest(np.eye(4)[None], np.zeros((1, 6)))


def test_solve_and_reach_equal_the_reference(setup, rng):
    """Nearest-joint solves give the reference's joints; point-to-point solves (the reference:
    LM, the flipped wrist and 20 random starts) are never farther from the seed, and the same
    joints whenever the reference found the nearest of the eight solutions."""
    ref, comp = setup.arm(), setup.compiled_arm()
    same = 0
    for q_goal in _random_q(rng, setup.robot, 12, 20.0):
        T = setup.robot.fkine(q_goal)
        seed = q_goal + 0.02
        np.testing.assert_allclose(comp.solve(T, seed=seed), ref.solve(T, seed=seed), atol=1e-9)
        try:
            a = ref.solve(T, seed=setup.q_desired, restarts=20)
        except JointLimitError:
            continue
        b = comp.solve(T, seed=setup.q_desired, restarts=20)
        np.testing.assert_allclose(setup.robot.fkine(b).A, T.A, atol=1e-9)
        assert np.max(np.abs(b - setup.q_desired)) <= np.max(np.abs(a - setup.q_desired)) + 1e-9
        same += bool(np.allclose(a, b, atol=1e-9))
    assert same >= 6
    # the desired configurations of the default setup: the same joints
    for rz in (-150, -60, 0, 45, 170):
        T_d = SE3.Trans(0, 0, -0.48) * SE3.Rz(rz, "deg")
        np.testing.assert_allclose(setup.reach(T_d), ref.solve(setup.ee_pose_for_camera(T_d), seed=setup.q_desired, restarts=20), atol=1e-9)


def test_command_sequences_with_noise_equal_the_reference(setup, rng):
    """Random camera-axis commands (some too large for the joint-step limit) with pose noise:
    the same joints and the same refusals, word for word, from the same generator."""
    kw = dict(noise=PoseNoise.up6(sigma_deg=0.01), max_joint_step_deg=8.0)
    ref = PoseCommandArm(setup.robot, setup.q_desired, rng=np.random.default_rng(4), **kw)
    comp = CompiledArm(setup.robot, setup.q_desired, rng=np.random.default_rng(4), **kw)
    refused = 0
    for _ in range(40):
        tw = np.concatenate([rng.normal(0, 0.03, 3), rng.normal(0, 6 * DEG, 3)])
        T = ref.measured_pose * SE3.Exp(tw)
        try:
            ref.command_pose(T)
            e_ref = None
        except Exception as e:
            e_ref = e
        try:
            comp.command_pose(T)
            e_comp = None
        except Exception as e:
            e_comp = e
        assert type(e_ref) is type(e_comp) and str(e_ref) == str(e_comp)
        refused += e_ref is not None
        np.testing.assert_allclose(comp.q, ref.q, atol=1e-9)
    assert 0 < refused < 40


def test_batch_arm_rows_are_independent(setup):
    """N arms in one BatchArm, commanded in another order, move as N separate reference arms
    (roboticstoolbox's LM, each with its own generator)."""
    q0 = np.repeat(setup.q_desired[None], 3, 0)
    b = BatchArm(setup.robot, q0, noise=PoseNoise.up6(), rngs=[np.random.default_rng(s) for s in range(3)])
    singles = [PoseCommandArm(setup.robot, setup.q_desired, noise=PoseNoise.up6(), rng=np.random.default_rng(s)) for s in range(3)]
    steps = [SE3.Tz(0.01 * (k + 1)) * SE3.Rz(3 * k, "deg") for k in range(3)]
    T = np.stack([(s.measured_pose * st).A for s, st in zip(singles, steps)])
    assert b.command(np.array([2, 0, 1]), T[[2, 0, 1]]) == [None, None, None]
    for s, t in zip(singles, T):
        s.command_pose(SE3(t, check=False))
    np.testing.assert_allclose(b.q, np.stack([s.q for s in singles]), atol=1e-9)
    with pytest.raises(ValueError, match="generator"):
        BatchArm(setup.robot, q0, noise=PoseNoise.up6())


ENVELOPES = {
    "normal": Envelope(),
    "hard": Envelope(lateral_mm=150, back_mm=(0, 450), rotation_deg=40, margin_px=20),
    "wide": Envelope(lateral_mm=250, back_mm=(0, 800), rotation_deg=40, margin_px=20),
}


def _compare_rows(n, envelope, joint_step_deg, seed):
    base = CampaignConfig().scenario
    sc = base.model_copy(update={"robot": base.robot.model_copy(update={"max_joint_step_deg": joint_step_deg})})
    cfg = CampaignConfig(trials=n, seed=seed, methods=("proposed", "ibvs", "2.5d", "pbvs"), mover="arm", envelope=envelope, noise_px=0.2,
                         hand_eye_mm=1.0, hand_eye_deg=0.3, focal_pct=(-2.0, 2.0), scenario=sc)  # fmt: skip
    trials = [make_trial(cfg, i) for i in range(n)]
    rows = run_trial_batch(cfg, TrialBatch(tuple(trials)))
    kinds = set()
    for t in trials:
        s = trial_scenario(cfg, t)
        for m in cfg.methods:
            run = run_method(m, s, features_only=True, seed=t.seed, arm=True, compiled_arm=False)  # the reference arm
            ref = summary_row(t, m, RunSummary.from_loop(run.result, run.T_desired, run.T_ec))
            got = rows.pop(0)
            assert (got["trial"], got["method"]) == (t.index, m)
            assert (got["steps"], got["stop_reason"]) == (ref["steps"], ref["stop_reason"])
            for k in ref:
                if k.startswith("err_"):  # mm / deg: 1e-9 m and rad in SI
                    assert abs(got[k] - ref[k]) < 1e-6 * (1 if k.endswith("_mm") else 180 / np.pi * 1e-3), (k, got[k], ref[k])
            kinds.add(ref["stop_reason"].split(":")[0])
    return kinds


@pytest.mark.parametrize("name", list(ENVELOPES))
def test_batched_arm_campaign_rows_equal_the_reference_arm(name):
    """The batched engine with the compiled arm writes the rows of the per-trial engine with the
    reference arm (roboticstoolbox's LM), all four laws: steps, stop reason, end-effector error."""
    _compare_rows(8, ENVELOPES[name], 30.0, seed=3)


@pytest.mark.slow
def test_batched_arm_rows_equal_the_reference_with_refusals():
    """The same on more trials, with a 4 deg joint-step limit so that steps are refused, retried
    at 1/2, 1/4, 1/8 and some runs stop with the refusal."""
    kinds = set()
    for name, env in ENVELOPES.items():
        kinds |= _compare_rows(60, env, 4.0, seed=5)
    assert "motion_refused" in kinds and "converged" in kinds


def test_refused_proposed_steps_fall_back_to_ibvs():
    """Issue 23: two held-out wide-envelope trials (seed 7) where the proposed law, carried far
    with little rotation, drives the UP6's wrist pitch B past 135 deg and every retry is
    refused. With the fallback (the default preset) the loop executes IBVS's step instead and
    the run converges, in both engines alike; the paper preset (no fallback) stops there."""
    env = ENVELOPES["wide"]
    cfg = CampaignConfig(trials=2000, seed=7, methods=("proposed",), mover="arm", envelope=env)
    trials = [make_trial(cfg, i) for i in (9, 1028)]
    rows = run_trial_batch(cfg, TrialBatch(tuple(trials)))
    for t, got in zip(trials, rows):
        sc = trial_scenario(cfg, t)
        run = run_method("proposed", sc, features_only=True, seed=t.seed, arm=True, compiled_arm=False)
        assert run.result.converged and got["converged"] and got["steps"] == RunSummary.from_loop(run.result, run.T_desired, run.T_ec).steps
        notes = [n for r in run.result.results for n in r.diagnostics.notes if "fallback" in n]
        assert notes and "joint limits" in notes[0]
        paper = sc.model_copy(update={"servo": sc.servo.model_copy(update={"preset": "paper"})})
        stop = run_method("proposed", paper, features_only=True, seed=t.seed, arm=True).result
        assert not stop.converged and stop.reason.startswith("motion_refused")
