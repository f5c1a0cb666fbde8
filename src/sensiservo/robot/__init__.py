"""The arm: the Motoman UP6 model, a pose-command controller and eq. (36).

- :mod:`.up6` -- the DH model (sources and uncertainty in its docstring and docs/robot.md),
  the default hand-eye transform and :func:`paper_setup`;
- :mod:`.arm` -- :class:`PoseCommandArm` (IK, joint limits, joint-step check, repeatability
  noise), :func:`camera_motion_to_ee` (eq. 36) and :func:`execute_camera_step`; the reference,
  on roboticstoolbox's LM search;
- :mod:`.kinematics` -- :class:`DHChain`: the DH model as arrays, batched forward kinematics and
  the UP6's closed-form IK (compiled);
- :mod:`.batch_arm` -- the same arm on that IK, for N arms (:class:`BatchArm`, the batched
  engine's) or one (:class:`CompiledArm`, the loop's mover's).
"""

from .arm import (
    CameraStep,
    JointLimitError,
    JointStepError,
    PoseCommandArm,
    PoseCommandError,
    PoseNoise,
    UnreachablePose,
    camera_motion_to_ee,
    execute_camera_step,
    pose_error,
)
from .batch_arm import BatchArm, CompiledArm, solve_poses
from .kinematics import DHChain
from .up6 import (
    DEFAULT_T_EC,
    PAPER_DESIRED_DISTANCE,
    DEFAULT_T_BASE_TARGET,
    UP6_DH,
    UP6_QLIM_DEG,
    UP6_QLIM_DEG_B_ALT,
    UP6_REACH_MM,
    UP6_REPEATABILITY_MM,
    PaperSetup,
    paper_setup,
    up6,
)

__all__ = [
    "BatchArm",
    "CompiledArm",
    "DHChain",
    "solve_poses",
    "CameraStep",
    "JointLimitError",
    "JointStepError",
    "PoseCommandArm",
    "PoseCommandError",
    "PoseNoise",
    "UnreachablePose",
    "camera_motion_to_ee",
    "execute_camera_step",
    "pose_error",
    "DEFAULT_T_EC",
    "PAPER_DESIRED_DISTANCE",
    "DEFAULT_T_BASE_TARGET",
    "UP6_DH",
    "UP6_QLIM_DEG",
    "UP6_QLIM_DEG_B_ALT",
    "UP6_REACH_MM",
    "UP6_REPEATABILITY_MM",
    "PaperSetup",
    "paper_setup",
    "up6",
]
