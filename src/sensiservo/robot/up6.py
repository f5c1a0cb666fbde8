"""The Yaskawa Motoman UP6 as a standard-DH model (:class:`~.kinematics.DHChain`), the default hand-eye
transform and the default setup of the paper's experiment (board pose in the robot base frame,
nominal desired joints).

Sources and uncertainty (docs/robot.md has the full discussion):

- link lengths a1 = 150, a2 = 570, a3 = 155, d6 = 95 mm: as in the standard-DH model of the
  UP6's successor, the Motoman HP6, in Corke's Robotics Toolbox for MATLAB
  (``mdl_MotomanHP6.m``, W. Swart 2007) -- the UP6 and HP6 share this arm geometry;
- d4 = 635 mm (that model's value), not the 640 mm of some tables: with 635 mm the wrist-centre
  (P-point) reach a1 + a2 + sqrt(a3^2 + d4^2) = 1373.6 mm matches the UP6's published
  1373 mm reach; 640 mm gives 1378.5 mm, the HP6's published reach;
- d1 = 450 mm (floor to L axis): approximate, from the outline drawings as commonly quoted;
  the MATLAB model puts its base frame at the shoulder (d1 = 0). It only moves the base frame;
- joint ranges: approximate, from the published UP6 specification as quoted in the brief
  (S +/-170, L +155/-90, U +190/-170, R +/-180, T +/-360 deg), not confirmed against a Yaskawa
  document. B is taken as +/-135 deg: the "+225/-45" often quoted is the same 270 deg span
  shifted by a 90 deg DH offset (the MATLAB model's B mastering angle is -90 deg). The default
  setup's wrist angle stays inside both readings (tests/test_robot.py checks it).

Joint convention (ours, chosen to follow Motoman's as far as known; the signs are not
confirmed): q = 0 is the Motoman zero -- upper arm vertical, forearm horizontal pointing
forward (+x of the base), wrist straight, flange facing forward. Base frame: origin on the
S axis at floor level, z up, x forward. L > 0 leans the upper arm forward, U > 0 raises the
forearm, B > 0 pitches the tool down. The flange frame at q = 0: z forward, x up, y = -y_base.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from spatialmath import SE3

from .arm import PoseCommandArm
from .batch_arm import CompiledArm, solve_poses
from .kinematics import DHChain

__all__ = [
    "UP6_DH",
    "UP6_QLIM_DEG",
    "UP6_QLIM_DEG_B_ALT",
    "UP6_REPEATABILITY_MM",
    "UP6_REACH_MM",
    "up6",
    "DEFAULT_T_EC",
    "DEFAULT_T_BASE_TARGET",
    "PAPER_DESIRED_DISTANCE",
    "PaperSetup",
    "paper_setup",
]

# Standard DH rows (d, a, alpha, theta offset), SI units: A_i = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha).
UP6_DH: tuple[tuple[float, float, float, float], ...] = (
    (0.450, 0.150, -np.pi / 2, 0.0),  # S
    (0.0, 0.570, np.pi, -np.pi / 2),  # L
    (0.0, 0.155, np.pi / 2, 0.0),  # U
    (0.635, 0.0, np.pi / 2, 0.0),  # R
    (0.0, 0.0, -np.pi / 2, 0.0),  # B
    (0.095, 0.0, 0.0, 0.0),  # T (flange)
)
UP6_QLIM_DEG = np.array([[-170.0, -90.0, -170.0, -180.0, -135.0, -360.0], [170.0, 155.0, 190.0, 180.0, 135.0, 360.0]])
# The other reading of the B range (+225/-45 deg), for checking that a setup does not depend on it.
UP6_QLIM_DEG_B_ALT = UP6_QLIM_DEG.copy()
UP6_QLIM_DEG_B_ALT[:, 4] = [-45.0, 225.0]
UP6_REPEATABILITY_MM = 0.08  # published pose repeatability, +/- mm
UP6_REACH_MM = 1373.0  # published horizontal reach of the P-point (wrist centre)


def up6(d4: float = UP6_DH[3][0], qlim_deg=UP6_QLIM_DEG) -> DHChain:
    """The UP6 model (SI units, joint limits in rad) as a :class:`~.kinematics.DHChain`
    (``.to_rtb()``: the same model in roboticstoolbox). ``d4`` and ``qlim_deg`` (2, 6) are
    parameters so the uncertain values can be varied (e.g. ``d4=0.640``)."""
    qlim = np.radians(np.asarray(qlim_deg, dtype=float))
    if qlim.shape != (2, 6) or np.any(qlim[0] >= qlim[1]):
        raise ValueError("qlim_deg must be (2, 6) with lower < upper")
    dh = np.array(UP6_DH, dtype=float)
    dh[3, 0] = d4
    return DHChain(dh, qlim, name="Motoman UP6", manufacturer="Yaskawa")


# Default hand-eye T_ec: camera pose in the flange frame. Optical axis along the tool z axis,
# optical centre 60 mm along tool x and 80 mm along tool z, plus a small mounting rotation
# (2 deg about x, then -1.5 deg about y, then 3 deg about z, intrinsic).
DEFAULT_T_EC = SE3.Trans(0.060, 0.0, 0.080) * SE3.Rx(2.0, "deg") * SE3.Ry(-1.5, "deg") * SE3.Rz(3.0, "deg")

# The board (target frame of sim.scene: origin at the rectangle centre, z into the board) hangs
# upright on a wall 1100 mm to the robot's left (+y of the base), its centre 700 mm in front of
# the S axis and 200 mm above the base plane; target x = base x, target y = -base z (down),
# target z = +base y (into the wall). The camera looks sideways at it. Why sideways and not
# down at a board on the floor (docs/robot.md, "Board placement"): along a column of camera
# poses 300-1350 mm from the board the wrist pitch B of a looking-down arm sweeps ~100 deg and
# leaves its range or meets the wrist singularity; looking sideways it stays within 51-121 deg.
DEFAULT_T_BASE_TARGET = SE3.Trans(0.70, 1.10, 0.20) * SE3.Rx(-np.pi / 2)
PAPER_DESIRED_DISTANCE = 0.48
# comfortable seed for the nominal desired configuration: B > 0, so the setup holds under both
# readings of the B range; T = -90 deg leaves +/-270 deg of wrist roll
_Q_SEED_DEG = (35.0, 49.0, -37.0, 127.0, 86.0, -90.0)


class PaperSetup(NamedTuple):
    """``(robot, T_ec, T_base_target, q_desired)``; unpacks like a tuple. ``q_desired``: the
    nominal configuration, camera :attr:`T_target_camera_desired` (480 mm in front of the
    board centre), from which point-to-point solves (:meth:`reach`) are seeded."""

    robot: DHChain
    T_ec: SE3
    T_base_target: SE3
    q_desired: np.ndarray

    @property
    def T_target_camera_desired(self) -> SE3:
        return SE3.Trans(0.0, 0.0, -PAPER_DESIRED_DISTANCE)

    def ee_pose_for_camera(self, T_tc: SE3) -> SE3:
        """Flange pose in the base frame that puts the camera at ``T_tc`` (target frame)."""
        return self.T_base_target * T_tc * self.T_ec.inv()

    def camera_in_target(self, T_base_ee: SE3) -> SE3:
        """Camera pose in the target frame for a flange pose in the base frame."""
        return self.T_base_target.inv() * T_base_ee * self.T_ec

    def arm(self, q=None, **kwargs) -> PoseCommandArm:
        """The reference :class:`PoseCommandArm` (roboticstoolbox's LM) at ``q`` (default
        ``q_desired``); ``kwargs`` go to it."""
        return PoseCommandArm(self.robot, self.q_desired if q is None else q, **kwargs)

    def compiled_arm(self, q=None, **kwargs) -> CompiledArm:
        """The same arm on the closed-form IK (:class:`~.batch_arm.CompiledArm`), as the loop's
        mover uses it."""
        return CompiledArm(self.robot, self.q_desired if q is None else q, **kwargs)

    def reach(self, T_tc: SE3, seed=None, restarts: int = 20) -> np.ndarray:
        """The joints, inside the limits, that put the camera at ``T_tc`` (target frame) and are
        nearest ``seed`` (default ``q_desired``): point-to-point, as :meth:`PoseCommandArm.move_to_pose`
        solves (closed form: :func:`~.batch_arm.solve_poses`). Raises
        :class:`~.arm.UnreachablePose` or :class:`~.arm.JointLimitError`."""
        seed = self.q_desired if seed is None else np.asarray(seed, dtype=float)
        q, err = solve_poses(self.robot, self.ee_pose_for_camera(T_tc).A[None], seed[None], restarts=restarts)
        if err[0] is not None:
            raise err[0]
        return q[0]


def paper_setup(robot: DHChain | None = None, T_ec: SE3 | None = None, T_base_target: SE3 | None = None) -> PaperSetup:
    """The default setup: UP6, :data:`DEFAULT_T_EC`, :data:`DEFAULT_T_BASE_TARGET` (or the given
    ones), and the joints that put the camera at ``SE3.Trans(0, 0, -0.48)`` in the target frame,
    nearest a fixed comfortable seed (deterministic; about (35, 49, -37, 127, 86, -90) deg for
    the default placement). Raises :class:`~.arm.PoseCommandError` if a given placement puts
    that pose out of reach."""
    robot = robot if robot is not None else up6()
    if not isinstance(robot, DHChain):
        raise TypeError("paper_setup: robot must be a DHChain (robot.up6())")
    T_ec = T_ec if T_ec is not None else DEFAULT_T_EC
    T_bt = T_base_target if T_base_target is not None else DEFAULT_T_BASE_TARGET
    T_be = T_bt * SE3.Trans(0.0, 0.0, -PAPER_DESIRED_DISTANCE) * T_ec.inv()
    q, err = solve_poses(robot, T_be.A[None], np.radians(_Q_SEED_DEG)[None], restarts=20)
    if err[0] is not None:
        raise err[0]
    return PaperSetup(robot, T_ec, T_bt, q[0])
