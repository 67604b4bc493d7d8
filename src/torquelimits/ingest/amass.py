"""Read AMASS ``.npz`` clips (SMPL, SMPL-H, SMPL-X pose layouts) into a Motion.

The skeleton of an SMPL-family clip is not in the clip: its joint positions are the body
model's ``J_regressor`` applied to the template shaped by the clip's ``betas``. The user
supplies the model file (under its own licence); its path comes from the corpus config.

Frames: the SMPL template stands Y up, while AMASS roots are rotated so that bodies stand Z up.
We express the template Z up as well (a fixed change of basis C, +90° about X) so that, as
everywhere in this package, the rest pose is upright in the world: offsets become C·o, local
rotations C·r·Cᵀ and the root rotation R·Cᵀ. SMPL rotates the root about ``J[0]`` and then
adds ``trans``, so the world root position is ``trans + J[0]`` (template numbers, unrotated).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from torquelimits.core.motion import Motion, MotionError, Skeleton, file_motion
from torquelimits.ingest.smpl_model import SMPL_JOINTS, SMPLModelError, load_smpl_model

#: Pose columns of the full ``poses`` array per model family: (family, joints).
#: Stage-ii keys, in the order they stack into the full pose vector.
STAGE_II_KEYS = ("root_orient", "pose_body", "pose_jaw", "pose_eye", "pose_hand")
_TEMPLATE_TO_Z_UP = Rotation.from_euler("x", 90, degrees=True).as_matrix()


class AMASSError(MotionError):
    """An AMASS clip that cannot be read; the message names the file and the problem."""


def _load_npz(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise AMASSError(f"{path}: file not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise AMASSError(f"{path}: not a readable .npz without pickles ({exc})") from None


def _stacked_poses(clip: dict[str, np.ndarray], path: Path, n_joints: int) -> np.ndarray:
    """Axis-angle poses (T, n_joints, 3) from either the ``poses`` or the stage-ii layout."""
    if "poses" in clip:
        poses = np.asarray(clip["poses"], dtype=float)
    elif "root_orient" in clip and "pose_body" in clip:
        parts = [np.asarray(clip[k], dtype=float) for k in STAGE_II_KEYS if k in clip]
        poses = np.concatenate(parts, axis=1)
    else:
        raise AMASSError(f"{path}: no 'poses' key and no stage-ii 'root_orient'/'pose_body' keys")
    if poses.ndim != 2 or poses.shape[1] % 3:
        raise AMASSError(f"{path}: pose array has shape {poses.shape}, expected (T, 3·joints)")
    have = poses.shape[1] // 3
    if have < n_joints:
        raise AMASSError(f"{path}: {have} pose joints but the body model has {n_joints}")
    if have > n_joints:
        # The model is smaller than the pose layout (e.g. SMPL-H poses on an SMPL body): keep the
        # 22 shared body joints and the first hand joints, which is SMPL's own reduction.
        poses = poses[:, : 3 * n_joints]
    return poses.reshape(len(poses), n_joints, 3)


def shaped_joints(model: dict[str, np.ndarray], betas: np.ndarray) -> np.ndarray:
    """Rest joint positions of a shaped SMPL-family body, (J, 3) m in the template frame.

    ``J = J_regressor · (v_template + shapedirs · betas)``; only as many betas as both the clip
    and the model have are used (AMASS stores 16, models carry 10 to 400).
    """
    shapedirs = np.asarray(model["shapedirs"], dtype=float)
    n = min(shapedirs.shape[-1], len(betas))
    vertices = np.asarray(model["v_template"], dtype=float) + shapedirs[..., :n] @ np.asarray(betas[:n], float)
    regressor = np.asarray(model["J_regressor"], dtype=float)
    return regressor @ vertices


def read_amass(
    path: str | Path,
    body_model_path: str | Path,
    frame_rate: float | None = None,
    clip_id: str | None = None,
    subject: str | None = None,
) -> Motion:
    """Read an AMASS clip, with the skeleton of its shaped body model.

    Parameters
    ----------
    path : the clip's ``.npz`` (keys ``poses`` or the stage-ii keys, ``trans``, ``betas``,
        ``mocap_framerate`` or ``mocap_frame_rate``)
    body_model_path : SMPL-family model file (``.npz``, or ``.pkl`` read with the restricted
        unpickler of :mod:`torquelimits.body.smpl`)
    frame_rate : float, optional, overrides the clip's rate (Hz)
    clip_id, subject : str, optional; default to the file stem and its parent folder name
    """
    path = Path(path)
    clip = _load_npz(path)
    for key in ("trans", "betas"):
        if key not in clip:
            raise AMASSError(f"{path}: missing key {key!r}")
    if frame_rate is None:
        key = next((k for k in ("mocap_framerate", "mocap_frame_rate") if k in clip), None)
        if key is None:
            raise AMASSError(f"{path}: missing key 'mocap_framerate' (or 'mocap_frame_rate')")
        frame_rate = float(np.asarray(clip[key]))

    try:
        model = load_smpl_model(body_model_path)
    except SMPLModelError as error:
        raise AMASSError(f"{path}: body model: {error}") from None
    if "kintree_table" not in model:
        raise AMASSError(f"{path}: body model {body_model_path} lacks key 'kintree_table'")
    parents = np.asarray(model["kintree_table"])[0].astype(np.int64)
    parents[0] = -1
    n_joints = len(parents)
    poses = _stacked_poses(clip, path, n_joints)
    trans = np.asarray(clip["trans"], dtype=float)
    if trans.shape != (len(poses), 3):
        raise AMASSError(f"{path}: 'trans' has shape {trans.shape}, expected ({len(poses)}, 3)")
    if not (np.isfinite(poses).all() and np.isfinite(trans).all()):
        raise AMASSError(f"{path}: poses or trans contain NaN or infinite values")

    joints = shaped_joints(model, np.asarray(clip["betas"], dtype=float).ravel())
    offsets = np.zeros_like(joints)
    offsets[1:] = joints[1:] - joints[parents[1:]]
    c = _TEMPLATE_TO_Z_UP
    local = Rotation.from_rotvec(poses.reshape(-1, 3)).as_matrix().reshape(len(poses), n_joints, 3, 3)
    local[:, 1:] = c @ local[:, 1:] @ c.T
    local[:, 0] = local[:, 0] @ c.T
    rotations = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_quat().reshape(len(poses), n_joints, 4)
    # SMPL model files carry no joint names: SMPL's own names for its 24 body joints (the SMPL
    # family preset maps them onto the canonical joints), numbered names for hand/face joints.
    names = tuple(model.get("joint_names", [SMPL_JOINTS[j] if j < len(SMPL_JOINTS) else f"joint{j:02d}"
                                            for j in range(n_joints)]))
    skeleton = Skeleton(names, parents, offsets @ c.T, _leaf_tips(model, joints, parents) @ c.T)
    return file_motion(path, skeleton, trans + joints[0], rotations, frame_rate, clip_id, subject,
                       default_subject=path.parent.name,
                       meta={"gender": str(np.asarray(clip.get("gender", ""))), "betas": np.asarray(clip["betas"])})


def _leaf_tips(model: dict[str, np.ndarray], joints: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """End offsets of leaf joints: the farthest template vertex skinned mostly to that joint.

    SMPL has no End Sites; without a tip the head, hands and feet would have no length and the
    standing height would miss the top of the head.
    """
    tips = np.zeros_like(joints)
    weights = model.get("weights")
    if weights is None:
        return tips
    dominant = np.asarray(weights).argmax(axis=1)
    vertices = np.asarray(model["v_template"], dtype=float)
    for j in set(range(len(parents))) - set(parents[1:].tolist()):
        own = vertices[dominant == j]
        if len(own):
            tips[j] = own[np.linalg.norm(own - joints[j], axis=1).argmax()] - joints[j]
    return tips
