"""Walk and run: feet and root designed in the world, legs by planar two-link inverse kinematics.

Each stance foot rolls over a fixed heel point, lies flat, then rolls over a fixed toe joint
with the toe segment flat on the ground; the swing is a quintic Hermite curve between the
toe-off and heel-strike states, so the joint angles are C1 (C2 except for finite acceleration
jumps at toe-off and heel strike). The root moves forward at a constant speed; in the run it is
ballistic in flight and driven by a half-sine ground force in stance. The root height is
lowered just enough that no leg is stretched beyond 97-98 % of its length (a straight knee is
the singularity of the IK), so the demo gait walks with slightly flexed knees (>= 28°).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from torquelimits.core.motion import Skeleton
from torquelimits.demo.curves import hermite5, rotate_sagittal, sagittal, smootherstep
from torquelimits.demo.poses import Design, compose_rotations
from torquelimits.demo.skeleton import (FORWARD, GRAVITY, LEFT, UP, DemoCorpusError, Subject, body_vector,
                                        contact_points, rest_root_height)


def two_link_leg(hip: np.ndarray, ankle: np.ndarray, thigh: float, shank: float) -> tuple[np.ndarray, np.ndarray]:
    """Planar (sagittal) inverse kinematics of a leg.

    Parameters
    ----------
    hip, ankle : (T, 3) world positions, m
    thigh, shank : segment lengths, m

    Returns
    -------
    thigh_swing : (T,) rad, forward swing of the thigh from hanging (world)
    knee_flexion : (T,) rad, >= 0 (the knee bends forward, as a human knee)
    """
    d = ankle - hip
    d_fwd, d_up = d @ FORWARD, d @ UP
    # Reach beyond a straight leg is clipped: the foot would then lag by the excess (checked).
    dist = np.clip(np.hypot(d_fwd, d_up), abs(thigh - shank) + 1e-9, thigh + shank - 1e-9)
    cos_knee_inner = (thigh ** 2 + shank ** 2 - dist ** 2) / (2 * thigh * shank)
    knee = np.pi - np.arccos(np.clip(cos_knee_inner, -1.0, 1.0))
    line = np.arctan2(d_fwd, -d_up)
    hip_inner = np.arcsin(np.clip(shank * np.sin(knee) / dist, -1.0, 1.0))
    return line + hip_inner, knee


@dataclass(frozen=True)
class FootGeometry:
    """Sagittal (forward, up) foot vectors, m: ankle -> heel contact, ankle -> toe joint."""

    heel: np.ndarray
    toe: np.ndarray
    ankle_height: float  # ankle above the ground with the foot flat


def foot_geometry(skeleton: Skeleton, height_m: float) -> FootGeometry:
    heel = sagittal(contact_points(height_m)["L_heel"][1])
    return FootGeometry(heel, sagittal(skeleton.offsets[skeleton.index("LeftToeBase")]), float(-heel[1]))


@dataclass(frozen=True)
class Gait:
    """Timing and foot design of a straight-line gait (phases are fractions of the cycle)."""

    period: float  # s, one stride (left heel strike to left heel strike)
    speed: float  # m/s, constant forward speed of the root
    foot_flat: float  # end of the heel rocker
    heel_off: float  # start of the toe rocker
    toe_off: float
    pitch_strike: float  # rad, foot pitch at heel strike (toes up > 0)
    pitch_final: float  # rad, < 0: where the toe rocker would end (toe-off comes before)
    toe_off_overrun: float  # cycle fraction by which the toe rocker outlasts the stance
    heel_lead: float  # cycle fraction by which the heel rocker's ramp precedes the strike
    lift_acceleration: float  # m/s², upward foot acceleration just after toe-off
    land_acceleration: float  # m/s², upward (braking) foot acceleration just before heel strike
    clearance: float  # m, extra mid-swing lift of the ankle
    swing_pitch_fraction: float  # fraction of the swing over which the foot pitch turns


def gait_foot(t: np.ndarray, first_strike: float, align: float, gait: Gait,
               foot: FootGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """World sagittal ankle path, foot pitch and toe extension of one foot.

    Stance: heel rocker (heel fixed, pitch -> 0), foot flat, toe rocker (toe joint fixed, toe
    segment flat on the ground, pitch towards ``pitch_final``). The pitch ramps are quintic
    ramps cut by the strike and the toe-off, so the foot meets and leaves the ground still
    turning; the swing is a quintic Hermite curve between the toe-off and heel-strike states
    (position, velocity, acceleration of the ankle and of the pitch) plus an extra upward
    acceleration at both ends (the toes leave and the heel meets the ground nearly
    vertically, so nothing slides) and an optional mid-swing lift. The result is C1
    everywhere and C2 except for the foot's vertical acceleration at toe-off and heel strike
    (a finite jump, as when the ground force appears or vanishes).

    Parameters
    ----------
    t : (T,) s
    first_strike : s, time of a heel strike of this foot
    align : cycle phase at which the flat foot's ankle lies under the root
    gait, foot : design and geometry

    Returns
    -------
    ankle : (T, 2) m (forward, up); pitch : (T,) rad; toe : (T,) rad toe extension;
    stance : (T,) bool; swing : (T,) swing progress in [0, 1] (0 in stance)
    """
    P = gait.period
    k = np.floor((t - first_strike) / P)
    p = (t - first_strike) / P - k
    flat_ankle = lambda step: np.stack([gait.speed * (first_strike + (step + align) * P),  # noqa: E731
                                        np.full_like(step, foot.ankle_height)], axis=-1)
    here, after = flat_ankle(k), flat_ankle(k + 1)
    heel_world, toe_world = here + foot.heel, here + foot.toe
    # The toe rocker is a quintic ramp that would end `toe_off_overrun` after toe-off: the foot
    # leaves the ground still rotating, as in real gait, instead of from rest.
    rocker = (gait.toe_off + gait.toe_off_overrun - gait.heel_off) * P
    x = np.clip((p - gait.heel_off) * P / rocker, 0.0, 1.0)
    # Likewise the heel rocker is the end of a ramp that began `heel_lead` before the strike:
    # the foot meets the ground still turning down.
    heel_rocker = (gait.foot_flat + gait.heel_lead) * P
    y = np.clip((p + gait.heel_lead) * P / heel_rocker, 0.0, 1.0)
    y_on = gait.heel_lead * P / heel_rocker
    pitch_start = gait.pitch_strike / (1.0 - float(smootherstep(np.array(y_on))))
    pitch = np.where(p < gait.foot_flat, pitch_start * (1.0 - smootherstep(y)), gait.pitch_final * smootherstep(x))
    ankle = np.where((p < gait.foot_flat)[:, None], heel_world - rotate_sagittal(foot.heel, pitch),
                     toe_world - rotate_sagittal(foot.toe, pitch))
    toe = np.where((p >= gait.heel_off) & (p < gait.toe_off), -pitch, 0.0)
    # Toe-off state of the rocker (pitch and ankle position, velocity, acceleration).
    x_off = (gait.toe_off - gait.heel_off) * P / rocker
    phi = gait.pitch_final * float(smootherstep(np.array(x_off)))
    omega = gait.pitch_final * 30.0 * x_off ** 2 * (1 - x_off) ** 2 / rocker
    alpha = gait.pitch_final * 60.0 * x_off * (1 - x_off) * (1 - 2 * x_off) / rocker ** 2
    arm, arm_normal = rotate_sagittal(foot.toe, np.array([phi]))[0], rotate_sagittal(foot.toe, np.array([phi + np.pi / 2]))[0]
    ankle_velocity = -omega * arm_normal
    ankle_acceleration = -alpha * arm_normal + omega ** 2 * arm
    omega_on = -pitch_start * 30.0 * y_on ** 2 * (1 - y_on) ** 2 / heel_rocker
    alpha_on = -pitch_start * 60.0 * y_on * (1 - y_on) * (1 - 2 * y_on) / heel_rocker ** 2
    lever = rotate_sagittal(foot.heel, np.array([gait.pitch_strike]))[0]
    lever_normal = rotate_sagittal(foot.heel, np.array([gait.pitch_strike + np.pi / 2]))[0]
    strike_velocity = -omega_on * lever_normal
    strike_acceleration = -alpha_on * lever_normal + omega_on ** 2 * lever
    # Swing from this step's toe-off pose to the next step's heel-strike pose.
    swing_time = (1.0 - gait.toe_off) * P
    u = (p - gait.toe_off) / (1.0 - gait.toe_off)
    lift, land = np.array([0.0, gait.lift_acceleration]), np.array([0.0, gait.land_acceleration])
    start = toe_world - arm
    end = after + foot.heel - rotate_sagittal(foot.heel, np.full(len(t), gait.pitch_strike))
    bump = 64.0 * np.clip(u, 0, 1) ** 3 * (1.0 - np.clip(u, 0, 1)) ** 3
    swing_ankle = hermite5(u, (start, ankle_velocity, ankle_acceleration + lift),
                            (end, strike_velocity, strike_acceleration + land), swing_time)
    swing_ankle[:, 1] += gait.clearance * bump
    turn_time = gait.swing_pitch_fraction * swing_time
    w = u / gait.swing_pitch_fraction
    swing_pitch = hermite5(u, (np.array([phi]), np.array([omega]), np.array([alpha])),
                            (np.array([gait.pitch_strike]), np.array([omega_on]), np.array([alpha_on])),
                            swing_time)[:, 0]
    # The toes relax so that the toe segment turns from flat to the strike pitch (never toes-down).
    swing_toe = -hermite5(w, (np.array([phi]), np.array([omega]), np.array([alpha])),
                           (np.zeros(1), np.zeros(1), np.zeros(1)), turn_time)[:, 0]
    stance = p < gait.toe_off
    ankle = np.where(stance[:, None], ankle, swing_ankle)
    pitch = np.where(stance, pitch, swing_pitch)
    toe = np.where(stance, toe, swing_toe)
    return ankle, pitch, toe, stance, np.where(stance, 0.0, np.clip(u, 0.0, 1.0))


def run_root_height(t: np.ndarray, first_strike: float, gait: Gait, touchdown_height: float) -> np.ndarray:
    """Root height of a run, (T,) m: ballistic in flight, a half-sine ground force in stance.

    Each step (half a stride) is a stance of duration Ts = toe_off·P then a flight Tf. With a
    vertical force m·K·sin(π τ / Ts) in stance, periodicity fixes K = g (Ts + Tf) π / (2 Ts):
    the take-off speed is V = g Tf / 2 and the root returns to its touchdown height. The
    acceleration is continuous (-g at both ends of the stance), so the root is C2.
    """
    step = 0.5 * gait.period
    ts = gait.toe_off * gait.period
    tf = step - ts
    if tf <= 0:
        raise DemoCorpusError("running design has no flight (toe-off after the opposite strike)")
    v = 0.5 * GRAVITY * tf
    k_force = GRAVITY * (ts + tf) * np.pi / (2.0 * ts)
    tau = np.mod(t - first_strike, step)
    stance = (touchdown_height - v * tau - 0.5 * GRAVITY * tau ** 2
              + k_force * ts / np.pi * (tau - ts / np.pi * np.sin(np.pi * tau / ts)))
    air = tau - ts
    flight = touchdown_height + v * air - 0.5 * GRAVITY * air ** 2
    return np.where(tau < ts, stance, flight)


def gait_motion(skeleton: Skeleton, subject: Subject, n: int, dt: float, rng: np.random.Generator,
          kind: str) -> tuple[np.ndarray, np.ndarray, list]:
    """Straight-line walk or run: feet and root designed in the world, legs by inverse kinematics.

    The stance foot's contact point (heel, then the whole flat foot, then the toe joint under
    which the ball lies) is fixed in the world by construction; the root moves forward at a
    constant speed and, in the run, ballistically in flight. The legs are solved by planar
    two-link IK from the hip to the ankle. The root height is then lowered just enough that no
    leg is stretched beyond ``max_reach`` of its length: a straight knee is the singularity of
    the IK, where joint velocities would blow up. Arms swing against the same-side hip.
    """
    h = subject.height_m
    scale = np.sqrt(h / 1.75)  # Froude-similar speeds and cadences
    jitter = lambda: 1.0 + rng.uniform(-0.04, 0.04)  # noqa: E731 — per-clip variation
    deg = np.deg2rad
    if kind == "walk":
        gait = Gait(period=1.05 * scale * jitter(), speed=1.25 * scale * jitter(), foot_flat=0.12,
                     heel_off=0.36, toe_off=0.62, pitch_strike=deg(18), pitch_final=deg(-60), toe_off_overrun=0.06, heel_lead=0.04,
                     lift_acceleration=22.0, land_acceleration=10.0, clearance=0.0,
                     swing_pitch_fraction=0.8)
        max_reach, trunk, elbow_mean, arm_gain, bounce = 0.97, deg(-3), deg(20), 0.6, 0.025 * h / 1.75
        swing_ankle = deg(0)
    elif kind == "run":
        gait = Gait(period=0.70 * scale * jitter(), speed=2.7 * scale * jitter(), foot_flat=0.09,
                     heel_off=0.14, toe_off=0.31, pitch_strike=deg(8), pitch_final=deg(-50), toe_off_overrun=0.05, heel_lead=0.03,
                     lift_acceleration=30.0, land_acceleration=25.0, clearance=0.0,
                     swing_pitch_fraction=0.6)
        max_reach, trunk, elbow_mean, arm_gain, bounce = 0.98, deg(-8), deg(85), 0.9, 0.0
        swing_ankle = deg(0)
    else:
        raise DemoCorpusError(f"unknown gait {kind!r}")
    t = np.arange(n) * dt
    foot = foot_geometry(skeleton, h)
    thigh = float(-skeleton.offsets[skeleton.index("LeftLeg")] @ UP)
    shank = float(-skeleton.offsets[skeleton.index("LeftFoot")] @ UP)
    hip_offset = sagittal(skeleton.offsets[skeleton.index("LeftUpLeg")])  # pelvis stays level
    strikes = {"L": 0.05 * gait.period, "R": 0.55 * gait.period}
    nominal = rest_root_height(h)
    if kind == "walk":
        # Highest at mid single support (phase 0.31 of either foot's cycle), lowest in double support.
        root_up = nominal + bounce * np.cos(4.0 * np.pi * (t - strikes["L"] - 0.31 * gait.period) / gait.period)
    else:
        root_up = run_root_height(t, strikes["L"], gait, nominal)
    root_fwd = gait.speed * t

    def lowering(align: float) -> tuple[float, dict]:
        """Root drop (m) that keeps both legs within max_reach, and the feet, for one alignment."""
        feet = {s: gait_foot(t, strikes[s], align, gait, foot) for s in "LR"}
        drop = 0.0
        for ankle, *_ in feet.values():
            dx = root_fwd + hip_offset[0] - ankle[:, 0]
            reach = max_reach * (thigh + shank)
            if np.any(np.abs(dx) >= reach):
                return np.inf, feet  # a foot out of the leg's reach at any height
            allowed = ankle[:, 1] + np.sqrt(reach ** 2 - dx ** 2) - hip_offset[1]
            drop = max(drop, float(np.max(root_up - allowed)))
        return drop, feet

    # Place the feet (the phase at which the flat foot lies under the root) so that the root
    # has to be lowered least: the legs then work as straight as the design allows.
    candidates = np.linspace(0.1, 0.45, 36)
    drops = [lowering(a)[0] for a in candidates]
    if not np.isfinite(min(drops)):
        raise DemoCorpusError(f"{kind}: the step is longer than the legs can reach")
    drop, feet = lowering(float(candidates[int(np.argmin(drops))]))
    root = root_fwd[:, None] * FORWARD + (root_up - drop)[:, None] * UP
    values: dict[str, np.ndarray] = {"lumbar": np.full(n, trunk), "neck": np.full(n, -trunk)}
    phases: list = []
    for s, long in (("L", "Left"), ("R", "Right")):
        ankle, pitch, toe, stance, swing = feet[s]
        lateral = skeleton.offsets[skeleton.index(f"{long}UpLeg")] @ LEFT
        hip3 = root + body_vector(hip_offset[0], lateral, hip_offset[1])
        ankle3 = ankle[:, :1] * FORWARD + ankle[:, 1:] * UP + lateral * LEFT
        thigh_swing, knee = two_link_leg(hip3, ankle3, thigh, shank)
        values[f"{s}hip"], values[f"{s}knee"] = thigh_swing, knee
        # Mid-swing the foot follows the shank at a neutral ankle (the end-point design alone
        # would leave it level while the shank swings far back); the blend weight and its first
        # two derivatives vanish at toe-off and heel strike, so the contact states are kept.
        blend = 64.0 * swing ** 3 * (1.0 - swing) ** 3
        pitch = pitch + blend * (thigh_swing - knee + swing_ankle - pitch)
        values[f"{s}ankle"] = pitch - (thigh_swing - knee)
        values[f"{s}toe"] = toe
        edges = np.flatnonzero(np.diff(np.r_[0, stance.astype(int), 0]))
        phases += [("pin", int(a), int(b), f"{s}_foot") for a, b in zip(edges[::2], edges[1::2])]
    for s, other in (("L", "R"), ("R", "L")):
        hip = values[f"{s}hip"]
        values[f"{s}shoulder"] = -arm_gain * (hip - hip.mean()) + deg(3)
        values[f"{s}shoulder_down"] = np.full(n, deg(80))
        values[f"{s}elbow"] = elbow_mean + deg(10) * np.sin(2 * np.pi * (t - strikes[other]) / gait.period)
    rotations = compose_rotations(skeleton, Design(n, values))
    return root, rotations, sorted(phases, key=lambda ph: ph[1])

