"""The demo world: axes, gravity, the CMU-style skeleton scaled to a subject, contact points.

The 31 joints, names and parents of the CMU BVH conversion (e.g. ``02_01.bvh``), defined here
in code. Segment lengths are fractions of standing height H from Drillis & Contini (1966) as
tabulated by Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed. (2009),
Fig. 4.1: hip (greater trochanter) 0.530 H, knee 0.285 H, ankle 0.039 H, shoulder 0.818 H,
chin 0.870 H, upper arm 0.186 H, forearm 0.146 H, hand 0.108 H, foot length 0.152 H, shoulder
width 0.259 H; the choices Winter does not give are in ``docs/decisions.md``. The rest pose
*is* the T pose (legs vertical, arms horizontal, every segment frame aligned with the world),
so zero rotation is the anatomical straight limb. Internally (Z up, metres) the CMU axes map
through :data:`torquelimits.ingest.bvh.UP_AXIS_TO_Z` to: left = +X, forward = -Y, up = +Z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from torquelimits.core.config import config_section
from torquelimits.core.motion import Skeleton

#: Internal (Z-up) directions of CMU's anatomical axes (left = +X, up = +Y, forward = +Z in the
#: file) after the reader's +90° turn about X.
LEFT = np.array([1.0, 0.0, 0.0])
FORWARD = np.array([0.0, -1.0, 0.0])
UP = np.array([0.0, 0.0, 1.0])
#: Rotation axis of "forward swing": positive angles move the distal end of a hanging segment
#: forward (hip flexion, ankle dorsiflexion), negative ones backward (knee flexion, trunk lean
#: forward for an upright segment is a negative swing).
SWING_AXIS = -LEFT
#: m/s², downward: the demo world's gravity is the schema's default ``dynamics.gravity``.
GRAVITY = float(config_section("dynamics")["gravity"])

# Anthropometric fractions of height H (Winter 2009 Fig. 4.1, see module docstring).
_HIP_HEIGHT, _KNEE_HEIGHT, _ANKLE_HEIGHT = 0.530, 0.285, 0.039
_SHOULDER_HEIGHT = 0.818
_UPPER_ARM, _FOREARM, _HAND = 0.186, 0.146, 0.108
_FOOT_LENGTH = 0.152
_HIP_HALF_WIDTH, _SHOULDER_HALF_WIDTH = 0.052, 0.115
_PELVIS_DROP = 0.05
_TOE_JOINT_HEIGHT = 0.012
_HEEL_BEHIND_ANKLE, _TOE_JOINT_AHEAD_OF_HEEL = 0.20, 0.73  # fractions of foot length

class DemoCorpusError(ValueError):
    """Bad demo-corpus settings, or a motion design that violates its own constraints."""


def body_vector(forward: float, left: float, up: float) -> np.ndarray:
    return forward * FORWARD + left * LEFT + up * UP


def demo_skeleton(height_m: float) -> Skeleton:
    """The CMU 31-joint skeleton scaled to a standing height.

    Parameters
    ----------
    height_m : float
        Standing height, m (sole to top of head at rest); 1.0 to 2.3.

    Returns
    -------
    Skeleton
        Joint order, names and parents of CMU's BVH files; offsets in metres, internal frame
        (Z up, left = +X, forward = -Y); rest pose = T pose standing on z = 0.
    """
    if not 1.0 <= height_m <= 2.3:
        raise DemoCorpusError(f"subject height {height_m} m is outside 1.0-2.3 m")
    h = height_m
    foot = _FOOT_LENGTH * h
    thigh = (_HIP_HEIGHT - _KNEE_HEIGHT) * h
    shank = (_KNEE_HEIGHT - _ANKLE_HEIGHT) * h
    trunk = (_SHOULDER_HEIGHT - _HIP_HEIGHT - _PELVIS_DROP) * h  # root to shoulder level
    toe_ahead = (_TOE_JOINT_AHEAD_OF_HEEL - _HEEL_BEHIND_ANKLE) * foot
    toe_tip = (1.0 - _TOE_JOINT_AHEAD_OF_HEEL) * foot
    # (name, parent, offset (fwd, left, up), End Site or None); "@" = side, mirrored for Right.
    leg = [
        ("@HipJoint", "Hips", (0, 0, 0), None),
        ("@UpLeg", "@HipJoint", (0, _HIP_HALF_WIDTH * h, -_PELVIS_DROP * h), None),
        ("@Leg", "@UpLeg", (0, 0, -thigh), None),
        ("@Foot", "@Leg", (0, 0, -shank), None),
        ("@ToeBase", "@Foot", (toe_ahead, 0, -(_ANKLE_HEIGHT - _TOE_JOINT_HEIGHT) * h),
         (toe_tip, 0, -_TOE_JOINT_HEIGHT * h)),
    ]
    arm = [
        ("@Shoulder", "Spine1", (0, 0, 0), None),
        ("@Arm", "@Shoulder", (0, _SHOULDER_HALF_WIDTH * h, 0.05 * h), None),
        ("@ForeArm", "@Arm", (0, _UPPER_ARM * h, 0), None),
        ("@Hand", "@ForeArm", (0, _FOREARM * h, 0), None),
        ("@FingerBase", "@Hand", (0, 0, 0), None),
        ("@HandIndex1", "@FingerBase", (0, 0.5 * _HAND * h, 0), (0, 0.5 * _HAND * h, 0)),
        ("@Thumb", "@Hand", (0, 0, 0), (0.03 * h, 0.03 * h, 0)),
    ]
    spine = [
        ("LowerBack", "Hips", (0, 0, 0), None),
        ("Spine", "LowerBack", (0, 0, 0.5 * (trunk - 0.05 * h)), None),
        ("Spine1", "Spine", (0, 0, 0.5 * (trunk - 0.05 * h)), None),
        ("Neck", "Spine1", (0, 0, 0), None),
        ("Neck1", "Neck", (0, 0, 0.05 * h), None),
        ("Head", "Neck1", (0, 0, (1.0 - 0.122 - _SHOULDER_HEIGHT) * h), (0, 0, 0.122 * h)),
    ]
    side_names = {"Left": ("Left", "L"), "Right": ("Right", "R")}
    rows = [("Hips", None, (0, 0, 0), None)]
    for side, (long, short) in side_names.items():
        sign = 1.0 if side == "Left" else -1.0
        for name, parent, off, end in leg:
            prefix = short if name == "@HipJoint" else long
            pre_parent = short if parent == "@HipJoint" else long
            mirror = lambda v: None if v is None else (v[0], sign * v[1], v[2])  # noqa: E731
            rows.append((name.replace("@", prefix), parent.replace("@", pre_parent), mirror(off), mirror(end)))
    rows += spine
    for side, (long, short) in side_names.items():
        sign = 1.0 if side == "Left" else -1.0
        for name, parent, off, end in arm:
            prefix = short if name == "@Thumb" else long
            mirror = lambda v: None if v is None else (v[0], sign * v[1], v[2])  # noqa: E731
            rows.append((name.replace("@", prefix), parent.replace("@", long), mirror(off), mirror(end)))
    # CMU's depth-first order: left leg, right leg, spine with head, left arm, right arm.
    order = ["Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
             "RHipJoint", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase",
             "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head",
             "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftFingerBase", "LeftHandIndex1", "LThumb",
             "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightFingerBase", "RightHandIndex1",
             "RThumb"]
    by_name = {r[0]: r for r in rows}
    names = tuple(order)
    parents = np.array([-1 if by_name[n][1] is None else names.index(by_name[n][1]) for n in names])
    offsets = np.array([body_vector(*by_name[n][2]) for n in names])
    end_offsets = np.array([np.zeros(3) if by_name[n][3] is None else body_vector(*by_name[n][3]) for n in names])
    return Skeleton(names, parents, offsets, end_offsets)


def rest_root_height(height_m: float) -> float:
    """Height of the root (pelvis) above the sole in the rest pose, m."""
    return (_HIP_HEIGHT + _PELVIS_DROP) * height_m


def contact_points(height_m: float) -> dict[str, tuple[str, np.ndarray]]:
    """Foot contact points used to pin the stance foot.

    Returns
    -------
    dict
        ``{"L_heel"|"L_ball"|"R_heel"|"R_ball": (segment name, (3,) point in that segment's
        frame, m)}``. The heel lies under and behind the ankle on the sole; the ball lies on
        the sole under the toe joint, in the toe segment's frame.
    """
    foot = _FOOT_LENGTH * height_m
    heel = body_vector(-_HEEL_BEHIND_ANKLE * foot, 0.0, -_ANKLE_HEIGHT * height_m)
    ball = body_vector(0.0, 0.0, -_TOE_JOINT_HEIGHT * height_m)
    return {"L_heel": ("LeftFoot", heel), "L_ball": ("LeftToeBase", ball),
            "R_heel": ("RightFoot", heel), "R_ball": ("RightToeBase", ball)}


@dataclass(frozen=True)
class Subject:
    """A demo subject: id, standing height (m), body mass (kg), gender."""

    subject: str
    height_m: float
    mass_kg: float
    gender: str

