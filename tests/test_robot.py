"""The UP6 model, the pose-command arm, eq. (36) and the paper setup (sensiservo.robot)."""

import numpy as np
import pytest
from spatialmath import SE3, SO3

from sensiservo.robot import (
    UP6_QLIM_DEG_B_ALT,
    UP6_REACH_MM,
    JointLimitError,
    JointStepError,
    PoseCommandArm,
    PoseCommandError,
    PoseNoise,
    UnreachablePose,
    camera_motion_to_ee,
    execute_camera_step,
    paper_setup,
    pose_error,
    up6,
)
from sensiservo.sim.scene import offset_pose

DEG = np.pi / 180
# Independent copy of the table in docs/robot.md: (d mm, a mm, alpha deg, theta offset deg).
DH_TABLE = [(450, 150, -90, 0), (0, 570, 180, -90), (0, 155, 90, 0), (635, 0, 90, 0), (0, 0, -90, 0), (95, 0, 0, 0)]


def dh_fk(q):
    """Standard DH product A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha), written out by hand."""
    T = np.eye(4)
    for qi, (d, a, alpha, off) in zip(q, DH_TABLE):
        th, al = qi + off * DEG, alpha * DEG
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        A = np.array([[ct, -st * ca, st * sa, a * 1e-3 * ct], [st, ct * ca, -ct * sa, a * 1e-3 * st], [0, sa, ca, d * 1e-3], [0, 0, 0, 1]])
        T = T @ A
    return T


@pytest.fixture(scope="module")
def robot():
    return up6()


@pytest.fixture(scope="module")
def setup():
    return paper_setup()


def random_q(rng, robot, n, margin_deg=10.0, min_b_deg=10.0):
    """Random joints at least ``margin_deg`` inside the limits and away from the wrist singularity."""
    lo, hi = robot.qlim[0] + margin_deg * DEG, robot.qlim[1] - margin_deg * DEG
    out = []
    while len(out) < n:
        q = rng.uniform(lo, hi)
        if abs(q[4]) >= min_b_deg * DEG:
            out.append(q)
    return np.array(out)


def hand_eye():
    """A non-trivial hand-eye transform: rotation about all axes and an offset."""
    return SE3.Trans(0.07, -0.03, 0.11) * SE3.RPY([25, -40, 60], unit="deg")


def assert_pose_close(A: SE3, B: SE3, tol_m=1e-9, tol_rad=1e-9):
    dt, dr = pose_error(A, B)
    assert dt <= tol_m and dr <= tol_rad, (dt, dr)


# -- model ---------------------------------------------------------------------------------


def test_fkine_matches_handwritten_dh(rng, robot):
    for q in rng.uniform(robot.qlim[0], robot.qlim[1], (100, 6)):
        np.testing.assert_allclose(robot.fkine(q).A, dh_fk(q), atol=1e-12)


def test_zero_pose_and_joint_signs(robot):
    T0 = robot.fkine(np.zeros(6))
    np.testing.assert_allclose(T0.t, [0.150 + 0.635 + 0.095, 0, 0.450 + 0.570 + 0.155], atol=1e-12)
    np.testing.assert_allclose(T0.R[:, 2], [1, 0, 0], atol=1e-12)  # flange faces forward
    q = np.zeros(6)
    q[1] = 20 * DEG  # L > 0: upper arm leans forward
    assert robot.fkine(q).t[0] > T0.t[0] + 0.1
    q = np.zeros(6)
    q[2] = 20 * DEG  # U > 0: forearm up
    assert robot.fkine(q).t[2] > T0.t[2] + 0.1
    q = np.zeros(6)
    q[4] = 30 * DEG  # B > 0: tool pitches down
    assert robot.fkine(q).R[2, 2] < -0.4


def test_wrist_centre_reach_matches_published(robot):
    """Max horizontal reach of the wrist centre (P-point) vs the published 1373 mm (docs/robot.md: d4)."""
    reach = 0.0
    for u in np.linspace(60, 90, 3001) * DEG:
        T = robot.fkine([0, 90 * DEG, u, 0, 0, 0])
        wc = T.t - 0.095 * T.R[:, 2]
        reach = max(reach, np.hypot(wc[0], wc[1]))
    assert abs(reach * 1e3 - UP6_REACH_MM) < 1.0


# -- IK and the pose-command interface -------------------------------------------------------


def test_ik_round_trip(rng, robot):
    qs = random_q(rng, robot, 60)
    for q in qs:
        T = robot.fkine(q)
        arm = PoseCommandArm(robot, np.clip(q + rng.uniform(-5, 5, 6) * DEG, robot.qlim[0], robot.qlim[1]))
        T_meas = arm.command_pose(T)
        assert_pose_close(T_meas, T, 1e-6, 1e-6)
        assert_pose_close(arm.commanded_pose, T, 0, 0)
        assert np.all(np.abs(arm.q - q) < 5.5 * DEG)  # same branch as the seed


def test_unreachable_pose_raises_and_arm_stays(setup):
    arm = setup.arm()
    q0, T0 = arm.q, arm.measured_pose
    with pytest.raises(UnreachablePose):
        arm.command_pose(SE3.Trans(2.5, 0.0, 0.5) * SE3.Rx(np.pi))
    with pytest.raises(UnreachablePose):
        arm.move_to_pose(SE3.Trans(0.0, 0.0, 3.0))
    with pytest.raises(PoseCommandError):  # through eq. (36): a 3 m camera step
        execute_camera_step(arm, setup.T_ec, [0, 0, 3.0, 0, 0, 0])
    np.testing.assert_array_equal(arm.q, q0)
    assert_pose_close(arm.measured_pose, T0, 0, 0)
    assert arm.n_commands == 0
    assert issubclass(UnreachablePose, RuntimeError)


def test_joint_limit_violation_raises(setup):
    robot = setup.robot
    q_bad = setup.q_desired.copy()
    q_bad[4] = 140 * DEG  # B beyond +135
    q_seed = q_bad.copy()
    q_seed[4] = 133 * DEG
    arm = PoseCommandArm(robot, q_seed)
    with pytest.raises(JointLimitError, match="joint 5"):
        arm.command_pose(robot.fkine(q_bad))
    np.testing.assert_array_equal(arm.q, q_seed)
    with pytest.raises(JointLimitError):
        PoseCommandArm(robot, q_bad)


def test_joint_step_limit(setup):
    robot, q = setup.robot, setup.q_desired
    q_far = q.copy()
    q_far[0] += 40 * DEG
    arm = PoseCommandArm(robot, q, max_joint_step_deg=30)
    with pytest.raises(JointStepError, match="joint 1"):
        arm.command_pose(robot.fkine(q_far))
    np.testing.assert_array_equal(arm.q, q)
    arm = PoseCommandArm(robot, q, max_joint_step_deg=45)
    arm.command_pose(robot.fkine(q_far))
    np.testing.assert_allclose(arm.q, q_far, atol=1e-6)


# -- eq. (36) -------------------------------------------------------------------------------


def test_eq36_camera_motion_to_ee_matches_pose_composition(rng, robot):
    T_ec = hand_eye()
    for q in random_q(rng, robot, 20):
        T_be = robot.fkine(q)
        M_c = SE3.Exp(np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.2, 0.2, 3)]))
        T_be_new = T_be * camera_motion_to_ee(M_c, T_ec)  # end-effector moved by the result
        executed = (T_be * T_ec).inv() * (T_be_new * T_ec)  # camera motion in its own frame
        assert_pose_close(executed, M_c)
        # ... which is the printed T_e = M_ex T_ca M_ex^-1 with M_ex = T_ec:
        assert_pose_close(camera_motion_to_ee(M_c, T_ec), T_ec * M_c * T_ec.inv())


def test_eq36_printed_order_with_T_ce_is_wrong(rng, robot):
    """Reading M_ex as the map from end-effector to camera coordinates (T_ce = T_ec^-1) in the
    printed order, T_e = T_ce T_ca T_ce^-1 = T_ec^-1 M_c T_ec, does not move the camera by M_c."""
    T_ec = hand_eye()
    T_ce = T_ec.inv()
    T_be = robot.fkine(random_q(rng, robot, 1)[0])
    for twist in ([0.02, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0.1, 0], [0.01, -0.02, 0.03, 0.05, -0.1, 0.08]):
        M_c = SE3.Exp(twist)
        wrong = T_be * (T_ce * M_c * T_ce.inv())
        executed = (T_be * T_ec).inv() * (wrong * T_ec)
        dt, dr = pose_error(executed, M_c)
        assert dt > 5e-3 or dr > 0.05, (twist, dt, dr)
    # a pure translation of the camera is a translation of the flange along a rotated direction:
    M_c = SE3.Trans(0.02, 0, 0)
    M_e = camera_motion_to_ee(M_c, T_ec)
    np.testing.assert_allclose(M_e.t, T_ec.R @ [0.02, 0, 0], atol=1e-12)
    np.testing.assert_allclose(M_e.R, np.eye(3), atol=1e-12)


# -- repeatability noise and executed camera motion -----------------------------------------


def test_noise_sample_statistics(rng):
    noise = PoseNoise(sigma_mm=0.05, sigma_deg=0.02)
    S = [noise.sample(rng) for _ in range(4000)]
    t = np.array([s.t for s in S])
    w = np.array([SO3(s.R).log(twist=True) for s in S])
    np.testing.assert_allclose(t.std(axis=0), 0.05e-3, rtol=0.06)
    np.testing.assert_allclose(w.std(axis=0), 0.02 * DEG, rtol=0.06)
    assert np.all(np.abs(t.mean(axis=0)) < 4 * 0.05e-3 / np.sqrt(4000))
    assert PoseNoise.up6().sigma_mm == pytest.approx(0.08 / 3)
    with pytest.raises(ValueError):
        PoseNoise(sigma_mm=-1)


def test_arm_noise_measured_vs_commanded(setup):
    noise = PoseNoise(sigma_mm=0.08, sigma_deg=0.01)
    arm = setup.arm(noise=noise, rng=np.random.default_rng(7))
    T_cmd = setup.ee_pose_for_camera(SE3.Trans(0, 0, -0.6))
    dev = []
    for _ in range(150):
        T_meas = arm.command_pose(T_cmd)
        assert_pose_close(arm.commanded_pose, T_cmd, 0, 0)
        E = T_cmd.inv() * T_meas  # deviation in the flange frame
        dev.append(np.concatenate([E.t, SO3(E.R).log(twist=True)]))
        assert_pose_close(arm.robot.fkine(arm.q), T_meas, 1e-12, 1e-12)  # the reported pose is the joints' pose (to rounding)
    dev = np.array(dev)
    np.testing.assert_allclose(dev[:, :3].std(axis=0), 0.08e-3, rtol=0.2)
    np.testing.assert_allclose(dev[:, 3:].std(axis=0), 0.01 * DEG, rtol=0.2)


def test_executed_camera_motion(setup, rng):
    T_ec = setup.T_ec
    # exact arm: executed == commanded; twist and SE3 steps agree
    arm = setup.arm(q=setup.arm().solve(setup.ee_pose_for_camera(SE3.Trans(0.03, -0.02, -0.7))))
    for _ in range(10):
        tw = np.concatenate([rng.uniform(-0.01, 0.01, 3), rng.uniform(-0.02, 0.02, 3)])
        st = execute_camera_step(arm, T_ec, tw)
        assert_pose_close(st.executed, SE3.Exp(tw), 1e-6, 1e-6)
        assert_pose_close(st.T_bc_after, arm.camera_pose(T_ec), 0, 0)
    st = execute_camera_step(arm, T_ec, SE3.Trans(-0.02, -0.01, 0))
    assert_pose_close(st.executed, SE3.Trans(-0.02, -0.01, 0), 1e-6, 1e-6)
    # noisy arm: executed != commanded, by about the noise; the executed motions chain to the measured pose
    arm = setup.arm(noise=PoseNoise(sigma_mm=0.05, sigma_deg=0.01), rng=np.random.default_rng(3))
    T_bc0, chained, devs = arm.camera_pose(T_ec), SE3(), []
    for _ in range(20):
        tw = np.concatenate([rng.uniform(-0.01, 0.01, 3), rng.uniform(-0.02, 0.02, 3)])
        before = arm.camera_pose(T_ec)
        st = execute_camera_step(arm, T_ec, tw)
        assert_pose_close(st.executed, before.inv() * arm.camera_pose(T_ec), 1e-12, 1e-12)
        devs.append(pose_error(st.executed, SE3.Exp(tw)))
        chained = chained * st.executed
    assert_pose_close(T_bc0 * chained, arm.camera_pose(T_ec), 1e-9, 1e-9)
    dt = np.array(devs)[:, 0]
    assert 1e-5 < np.median(dt) < 1e-3  # noise of two poses (~0.05 mm each) plus the camera lever arm
    with pytest.raises(ValueError):
        execute_camera_step(arm, T_ec, [0, 0, np.nan, 0, 0, 0])


# -- the paper setup ------------------------------------------------------------------------


def test_paper_setup_desired_pose(setup):
    robot, T_ec, T_bt, q_d = setup
    lo, hi = robot.qlim
    assert np.all(q_d - lo > 20 * DEG) and np.all(hi - q_d > 20 * DEG)
    assert abs(q_d[4]) > 20 * DEG  # away from the wrist singularity
    T_tc = setup.camera_in_target(robot.fkine(q_d))
    assert_pose_close(T_tc, SE3.Trans(0, 0, -0.48), 1e-6, 1e-6)
    z_cam = (robot.fkine(q_d) * T_ec).R[:, 2]
    assert z_cam[1] > 0.99  # optical axis points sideways (+y) at the board on the wall
    # the hand-eye default: optical axis along tool z, offset 60 mm (x) and 80 mm (z)
    np.testing.assert_allclose(T_ec.t, [0.06, 0, 0.08])
    assert np.degrees(np.arccos(T_ec.R[2, 2])) < 5


def envelope_offsets(rng, n):
    """Random offsets [mm, mm, mm, deg, deg, deg] in the desired camera frame, plus the 64 box vertices."""
    rand = np.column_stack([rng.uniform(-100, 100, (n, 2)), -rng.uniform(100, 350, n), rng.uniform(-15, 15, (n, 3))])
    grid = np.array(np.meshgrid(*[[-100, 100]] * 2, [-100, -350], *[[-15, 15]] * 3, indexing="ij")).reshape(6, -1).T
    return np.vstack([rand, grid])


@pytest.mark.parametrize("qlim", ["default", "B_alt"])
def test_default_setup_reachable(rng, qlim):
    """The usual cases are reachable with the default board placement, under either reading of
    the B range: desired poses 300-1000 mm from the board at any rotation about the optical axis,
    and from each the initial-pose envelope (+/-100 mm lateral, 100-350 mm back, +/-15 deg: its 64
    vertices at four rotations, random poses at the others) -- IK verified with the DH model's own
    fkine, joints inside the limits with a margin, the wrist away from its singularity."""
    setup = paper_setup(robot=up6() if qlim == "default" else up6(qlim_deg=UP6_QLIM_DEG_B_ALT))
    robot = setup.robot
    lo, hi = robot.qlim
    worst, n = np.inf, 0
    for d in (300, 480, 650, 800, 1000):
        for rz in range(-180, 180, 30):
            T_d = SE3.Trans(0, 0, -d * 1e-3) * SE3.Rz(rz, "deg")
            q_d = setup.reach(T_d)
            offsets = envelope_offsets(rng, 0) if rz % 90 == 0 else envelope_offsets(rng, 6)[:6]
            for T_tc, seed in [(T_d, None)] + [(offset_pose(T_d, o), q_d) for o in offsets]:
                q = setup.reach(T_tc, seed=seed)
                assert_pose_close(setup.camera_in_target(robot.fkine(q)), T_tc, 1e-6, 1e-6)
                assert np.all((q >= lo) & (q <= hi))
                assert abs(q[4]) > 30 * DEG
                worst, n = min(worst, np.min(np.minimum(q - lo, hi - q))), n + 1
    assert n == 5 * (4 * 65 + 8 * 7)
    assert worst > 10 * DEG, np.degrees(worst)


@pytest.mark.parametrize("sign", [1, -1])
@pytest.mark.parametrize("distance_mm", [300, 800, 1000, 1250, 1350])
def test_optical_axis_rotation_path(setup, distance_mm, sign):
    """Regression (issue 12): rotating the camera about its optical axis from 0 to 180 deg in
    5 deg steps is executed with no refusal and no joint jump larger than the step implies (one
    5 deg step moves no joint more than 10 deg); the wrist roll T goes on past +/-180 deg rather
    than wrapping. From 300 mm to 1350 mm (the desired 1000 mm plus the envelope's 350 mm back).
    With the board flat in front of the robot (before issue 12), the 26th step at 1250 mm was
    refused ("no IK solution reaches the pose"; B near its limit) and 1350 mm was out of reach."""
    arm = setup.arm()
    arm.move_to_pose(setup.ee_pose_for_camera(SE3.Trans(0, 0, -distance_mm * 1e-3)))
    T0, q_prev, t_start = arm.camera_pose(setup.T_ec), arm.q, arm.q[5]
    for k in range(36):
        st = execute_camera_step(arm, setup.T_ec, SE3.Rz(sign * 5, "deg"))
        assert_pose_close(st.executed, SE3.Rz(sign * 5, "deg"), 1e-6, 1e-6)
        assert np.max(np.abs(arm.q - q_prev)) < 10 * DEG, (k, np.degrees(arm.q - q_prev))
        q_prev = arm.q
    assert_pose_close(arm.camera_pose(setup.T_ec), T0 * SE3.Rz(180, "deg"), 1e-5, 1e-5)
    assert sign * (arm.q[5] - t_start) == pytest.approx(np.pi, abs=15 * DEG)  # the roll did the turn
    assert arm.n_commands == 37


def test_solve_takes_the_nearest_turn_of_the_wrist_roll(setup):
    """T (+/-360 deg) has two joint values for one pose; the solution is the one nearest the seed."""
    q = setup.q_desired.copy()
    q[5] = 200 * DEG
    T = setup.robot.fkine(q)
    arm = setup.arm()
    for seed_t, expect in ((150, 200), (-100, -160), (300, 200), (-300, -160)):
        seed = q.copy()
        seed[5] = seed_t * DEG
        got = arm.solve(T, seed=seed)
        assert np.degrees(got[5]) == pytest.approx(expect, abs=1e-6)
        np.testing.assert_allclose(got[:5], q[:5], atol=1e-6)


def test_point_to_point_picks_the_smallest_motion(setup, rng):
    """Point-to-point solves (random restarts allowed) never move farther than one plain
    roboticstoolbox LM search from the same seed (DHRobot.ikine_LM, a separate implementation)."""
    robot = setup.robot
    arm = setup.arm()
    for q_goal in random_q(rng, robot, 15, margin_deg=20, min_b_deg=20):
        T = robot.fkine(q_goal)
        ref = robot.to_rtb().ikine_LM(T, q0=setup.q_desired, ilimit=100, slimit=1, tol=1e-18, joint_limits=False)
        q = arm.solve(T, seed=setup.q_desired, restarts=20)
        assert_pose_close(robot.fkine(q), T, 1e-6, 1e-6)
        if ref.success and np.all((ref.q >= robot.qlim[0]) & (ref.q <= robot.qlim[1])):
            assert np.max(np.abs(q - setup.q_desired)) <= np.max(np.abs(ref.q - setup.q_desired)) + 1e-6


# -- the arm as the loop's mover --------------------------------------------------------------


def test_mover_retries_a_refused_step_at_a_smaller_scale(setup):
    """A 10 deg optical-axis step the joint-step limit (8 deg) refuses is made at half scale; the
    motion reported is the one made (the camera's pose change in the target frame, exact arm)."""
    from sensiservo.sim.arm_mover import ArmMover
    from sensiservo.sim.loop import MotionRefused

    mover = ArmMover(setup, max_joint_step_deg=8.0)
    T0 = mover.start(SE3.Trans(0.01, -0.02, -0.7))
    T1, executed = mover.move(T0, SE3.Rz(10, "deg"))
    assert_pose_close(executed, T0.inv() * T1, 1e-9, 1e-9)
    assert_pose_close(executed, SE3.Rz(5, "deg"), 1e-6, 1e-6)
    T2, executed = mover.move(T1, SE3.Rz(6, "deg"))  # allowed at full scale
    assert_pose_close(executed, SE3.Rz(6, "deg"), 1e-6, 1e-6)
    with pytest.raises(MotionRefused, match="also refused at 1/2, 1/4, 1/8"):
        mover.move(T2, SE3.Trans(0, 0, 3.0))  # 3 m away: out of reach at every scale
    assert_pose_close(mover.setup.camera_in_target(mover.arm.measured_pose), T2, 1e-9, 1e-9)


def test_mover_starts_at_the_desired_configuration(setup):
    """With ``T_desired`` the arm stands at the joints of the desired pose (nearest the nominal
    ones) before the joint move to the initial pose; an unreachable desired pose is refused as such."""
    from sensiservo.sim.arm_mover import ArmMover
    from sensiservo.sim.loop import MotionRefused

    T_d = SE3.Trans(0.02, 0, -0.9) * SE3.Rz(150, "deg")
    mover = ArmMover(setup, T_desired=T_d)
    mover.start(T_d * SE3.Trans(0, 0, -0.2))
    q_d = setup.reach(T_d)
    assert_pose_close(setup.camera_in_target(setup.robot.fkine(q_d)), T_d, 1e-6, 1e-6)
    assert np.max(np.abs(mover.arm.q - q_d)) < 40 * DEG  # the initial pose on the desired pose's branch
    with pytest.raises(MotionRefused, match="desired pose"):
        ArmMover(setup, T_desired=SE3.Trans(0, 0, -3.0)).start(SE3.Trans(0, 0, -0.6))


@pytest.mark.parametrize("rz", [0, 90, 180])
def test_far_desired_pose_servoes_with_the_arm(rz):
    """Regression (issue 12): desired pose 1000 mm from the board, at 0/90/180 deg about the
    optical axis, the paper's initial offset (300 mm back): every method converges with the arm.
    With the board flat in front of the robot the initial pose was out of reach, found only
    when the run started."""
    from sensiservo.sim.experiment import PAPER_METHODS, run_method
    from sensiservo.sim.scenario import Scenario

    sc = Scenario.model_validate({"desired": {"distance_mm": 1000, "pose_mm_deg": [0, 0, -1000, 0, 0, rz]}, "initial": {"offset_mm_deg": [40, 30, -300, 6, -8, 15]}})
    for m in PAPER_METHODS:
        res = run_method(m, sc).result
        assert res.converged, (m, res.reason)
