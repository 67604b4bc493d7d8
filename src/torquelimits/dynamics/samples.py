"""What the dynamics stage computes for a clip (:class:`ClipDynamics`) and the rows it becomes.

:func:`samples_table` gives the per-(frame, joint) samples
(:data:`torquelimits.core.tables.SAMPLES`), :func:`clip_summary` the per-clip summary row
(:data:`torquelimits.core.tables.CLIP_SUMMARY`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from torquelimits.body.segments import BodyModel
from torquelimits.core.motion import Motion
from torquelimits.core.rotations import quaternion_log
from torquelimits.core.tables import SAMPLES, conform
from torquelimits.dynamics.contacts import GroundPlane
from torquelimits.dynamics.kinematics import Kinematics
from torquelimits.dynamics.qp import QP_STATUSES, STATUS_FAILED


@dataclass(frozen=True)
class ClipDynamics:
    """Everything the stage computes for one clip (T frames, J joints, C contact points).

    Attributes
    ----------
    kinematics : Kinematics (filtered)
    contact_points : (T, C, 3) m, world positions of the candidate points
    contact_segments : (C,) int, segment index of each candidate point
    active : (T, C) bool, contact flags
    ground : GroundPlane, the clip's ground (m)
    forces : (T, C, 3) N, ground reaction force at each point (world axes)
    status : (T,) str, QP status per frame
    root_residual : (T, 6) N and N·m, root wrench left unexplained (force, moment)
    root_wrench : (T, 6) N and N·m, root wrench the ground must supply (force, moment about the
        root joint origin, world axes; RNEA without contacts); None where not computed
    joint_torques : (T, J, 3) N·m, torque the parent exerts on segment j, segment frame j
    """

    kinematics: Kinematics
    contact_points: np.ndarray
    contact_segments: np.ndarray
    active: np.ndarray
    ground: GroundPlane
    forces: np.ndarray
    status: np.ndarray
    root_residual: np.ndarray
    joint_torques: np.ndarray
    root_wrench: np.ndarray | None = None



def samples_table(motion: Motion, result: ClipDynamics, corpus: str) -> pa.Table:
    """The per-(frame, joint) samples of one clip (:data:`torquelimits.core.tables.SAMPLES`).

    Frames whose QP failed are left out (their torques are not numbers); the clip summary
    counts them.
    """
    kin = result.kinematics
    n_joints = motion.skeleton.n_joints
    keep = np.flatnonzero(result.status != STATUS_FAILED)
    joints = np.arange(1, n_joints)
    n_rows = len(keep) * len(joints)
    frame = np.repeat(keep, len(joints))
    rotvec = quaternion_log(kin.rotations[keep][:, joints].reshape(-1, 4))
    omega = kin.angular_velocity[keep][:, joints].reshape(-1, 3)
    tau = result.joint_torques[keep][:, joints].reshape(-1, 3)
    grf = np.nansum(np.where(result.active[..., None], result.forces, 0.0), axis=1)  # (T, 3)
    residual = result.root_residual
    status_values, status_index = np.unique(result.status[keep].astype(str), return_inverse=True)

    def strings(dictionary, indices) -> pa.Array:
        return pa.DictionaryArray.from_arrays(pa.array(indices, pa.int32()), pa.array(dictionary)).cast(pa.string())

    def per_frame(values: np.ndarray) -> np.ndarray:
        return np.repeat(values[keep], len(joints))

    columns = {
        "corpus": strings([corpus], np.zeros(n_rows, np.int32)),
        "clip": strings([motion.clip_id], np.zeros(n_rows, np.int32)),
        "subject": strings([motion.subject], np.zeros(n_rows, np.int32)),
        "frame": frame.astype(np.int32), "time": frame / motion.frame_rate,
        "joint": strings(list(motion.skeleton.names), np.tile(joints, len(keep)).astype(np.int32)),
        **{f"{name}_{axis}": values[:, a] for name, values in (("rot", rotvec), ("omega", omega), ("tau", tau))
           for a, axis in enumerate("xyz")},
        "n_contacts": per_frame(result.active.sum(axis=1).astype(np.int16)),
        "grf_x": per_frame(grf[:, 0]), "grf_y": per_frame(grf[:, 1]), "grf_z": per_frame(grf[:, 2]),
        "residual_force": per_frame(np.linalg.norm(residual[:, :3], axis=1)),
        "residual_moment": per_frame(np.linalg.norm(residual[:, 3:], axis=1)),
        "qp_status": strings(list(status_values), np.repeat(status_index.astype(np.int32), len(joints))),
    }
    return conform(pa.table(columns), SAMPLES, f"samples of {motion.clip_id}")


def clip_summary(motion: Motion, body: BodyModel, result: ClipDynamics, corpus: str,
                 gravity: float) -> dict[str, Any]:
    """One row of the per-clip summary (:data:`torquelimits.core.tables.CLIP_SUMMARY`).

    ``gravity`` (m/s²) is the one the dynamics used (``DynamicsSettings.gravity``).
    """
    weight = body.total_mass * gravity
    residual = np.linalg.norm(result.root_residual[:, :3], axis=1)
    finite = residual[np.isfinite(residual)]
    status = result.status
    grf_z = np.nansum(np.where(result.active, result.forces[..., 2], 0.0), axis=1)
    return {
        "corpus": corpus, "clip": motion.clip_id, "subject": motion.subject, "frames": motion.n_frames,
        "body_mass_kg": body.total_mass,
        "residual_force_median_pct_bw": float(np.median(finite) / weight * 100) if len(finite) else np.nan,
        "residual_force_p95_pct_bw": float(np.percentile(finite, 95) / weight * 100) if len(finite) else np.nan,
        "contact_fraction": float(np.mean(result.active.any(axis=1))),
        "mean_grf_z_pct_bw": float(np.mean(grf_z) / weight * 100),
        "ground_height_m": result.ground.height,
        "ground_tilt_deg": float(np.degrees(np.arctan(np.hypot(*result.ground.slope)))),
        **{f"frames_{s}": int(np.sum(status == s)) for s in QP_STATUSES},
    }
