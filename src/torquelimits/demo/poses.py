"""Joint rotations of a demo pose from designed angles, and points relative to the root by FK."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from torquelimits.core.motion import Skeleton, forward_kinematics, identity_rotations
from torquelimits.demo.skeleton import FORWARD, SWING_AXIS, UP


@dataclass
class Design:
    """Designed joint angles (rad) of one clip; sagittal unless named otherwise, (T,) each."""

    n: int
    values: dict

    def get(self, key: str) -> np.ndarray:
        return self.values.get(key, np.zeros(self.n))


def rotvec(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    return np.asarray(angle)[:, None] * axis[None, :]


def swing_rotation(angle: np.ndarray) -> Rotation:
    return Rotation.from_rotvec(rotvec(SWING_AXIS, angle))


def compose_rotations(skeleton: Skeleton, design: Design) -> np.ndarray:
    """Local quaternions (T, J, 4) from designed angles.

    Keys (``@`` = ``L``/``R``): ``pelvis`` (root forward swing; negative tilts the trunk
    forward), ``lumbar``, ``thorax``, ``neck`` (forward swing of the spine joints), ``@hip``
    (flexion), ``@knee`` (flexion, applied as a backward swing), ``@ankle`` (dorsiflexion),
    ``@toe`` (toe extension, toes up), ``@shoulder_down`` (arm lowered from the T pose towards
    the side), ``@shoulder`` (forward swing of the lowered arm), ``@elbow`` (flexion).

    Secondary motions, derived from those so every joint the limits model moves: the lumbar
    joint undoes 15 % of the pelvis tilt and the upper thoracic joint gives it back (so the
    chest's orientation, which the crouch's hand placement relies on, is unchanged), the lumbar joint bends sideways by 6 % of the hip-flexion difference, the
    middle spine (``Spine``) takes 30 % of the lumbar and thoracic swing plus a thoracic counter-
    rotation about the vertical of 12 % of the hip-flexion difference (the trunk's gait
    twist), the lower neck (``Neck``) undoes that twist so the head keeps facing forward, and
    each wrist (``@Hand``) flexes by 30 % of its elbow flexion plus 10 % of its shoulder swing.
    """
    n, names = design.n, skeleton.names
    quats = identity_rotations(n, skeleton.n_joints)

    def put(joint: str, rotation: Rotation) -> None:
        quats[:, names.index(joint)] = rotation.as_quat()

    put("Hips", swing_rotation(design.get("pelvis")))
    stride = design.get("Lhip") - design.get("Rhip")
    bend = Rotation.from_rotvec(rotvec(FORWARD, 0.06 * stride))
    put("LowerBack", swing_rotation(design.get("lumbar") - 0.15 * design.get("pelvis")) * bend)
    twist = 0.12 * stride
    put("Spine", swing_rotation(0.3 * (design.get("lumbar") + design.get("thorax"))) * Rotation.from_rotvec(rotvec(UP, twist)))
    put("Spine1", swing_rotation(design.get("thorax") + 0.15 * design.get("pelvis")))
    put("Neck", Rotation.from_rotvec(rotvec(UP, -twist)))
    put("Neck1", swing_rotation(design.get("neck")))
    for s, long in (("L", "Left"), ("R", "Right")):
        sign = 1.0 if s == "L" else -1.0
        put(f"{long}UpLeg", swing_rotation(design.get(f"{s}hip")))
        put(f"{long}Leg", swing_rotation(-design.get(f"{s}knee")))
        put(f"{long}Foot", swing_rotation(design.get(f"{s}ankle")))
        put(f"{long}ToeBase", swing_rotation(design.get(f"{s}toe")))
        # Lower the arm about the forward axis first, then swing it in the sagittal plane.
        down = Rotation.from_rotvec(rotvec(-sign * FORWARD, design.get(f"{s}shoulder_down")))
        put(f"{long}Arm", swing_rotation(design.get(f"{s}shoulder")) * down)
        # Elbow flexion brings the forearm forward when the arm hangs: about the arm's up axis.
        put(f"{long}ForeArm", Rotation.from_rotvec(rotvec(-sign * UP, design.get(f"{s}elbow"))))
        wrist = 0.3 * design.get(f"{s}elbow") + 0.1 * design.get(f"{s}shoulder")
        put(f"{long}Hand", Rotation.from_rotvec(rotvec(-sign * UP, wrist)))
    return quats


def relative_kinematics(skeleton: Skeleton, rotations: np.ndarray, points: dict) -> tuple[dict, np.ndarray]:
    """Contact points relative to the root position, and joint positions relative to it.

    Returns
    -------
    dict name -> (T, 3) m, and (T, J, 3) m
    """
    n = rotations.shape[0]
    positions, orientations = forward_kinematics(skeleton, np.zeros((n, 3)), rotations)
    rel = {}
    for name, (segment, local) in points.items():
        j = skeleton.index(segment)
        rel[name] = positions[:, j] + orientations[:, j] @ local
    return rel, positions

