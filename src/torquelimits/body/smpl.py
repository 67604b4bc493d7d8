"""SMPL-family body meshes (SMPL, SMPL-H, SMPL-X) from a user-supplied model file.

The file is read by :func:`torquelimits.ingest.smpl_model.load_smpl_model`.
"""

from __future__ import annotations


import numpy as np

from torquelimits.body.segments import BodyMesh
from torquelimits.ingest.families import PRESETS
from torquelimits.ingest.smpl_model import SMPL_JOINTS, SMPLModelError

#: SMPL mesh segments carried by each canonical joint (the ``smpl`` family preset read
#: backwards; SMPL's hand joint goes to the wrist), for an SMPL body on a skeleton of another
#: family (:func:`torquelimits.body.segments.canonical_segment_map` hands a canonical joint
#: the skeleton lacks to its carrier; canonical joints SMPL lacks, like ``neck_upper``, get none).
CANONICAL_SMPL_SEGMENTS: dict[str, tuple[str, ...]] = {
    canonical: (smpl,) + ((f"{smpl.split('_')[0]}_hand",) if canonical.startswith("wrist") else ())
    for smpl, canonical in PRESETS["smpl"][1].items()}


def smpl_body_mesh(model: dict[str, np.ndarray], betas: np.ndarray, source: str = "smpl",
                   segment_names: tuple[str, ...] | None = None) -> BodyMesh:
    """Shaped SMPL rest mesh, converted from SMPL's Y up to Z up, as a :class:`BodyMesh`.

    Joints come from ``J_regressor`` applied to the shaped template. Without ``segment_names``,
    extra joints beyond the 24 of SMPL (SMPL-H/X hands, jaw, eyes) have their skinning weight
    added to the nearest SMPL ancestor by index order (hand joints to the wrist, face joints to
    the head) and the segments are called :data:`SMPL_JOINTS`. With ``segment_names`` (one per
    joint of the file, e.g. the names of the skeleton that :func:`torquelimits.ingest.amass.read_amass`
    builds from the same file) every joint keeps its own segment.

    Parameters
    ----------
    model : dict from :func:`load_smpl_model`
    betas : (S',) float, S' <= number of shape components in the file
    source : str, named in messages
    segment_names : optional tuple of K str, K = joints of the file
    """
    betas = np.asarray(betas, dtype=float).ravel()
    n_shape = model["shapedirs"].shape[2]
    if betas.size > n_shape:
        raise SMPLModelError(f"{source}: {betas.size} betas but the model has {n_shape} shape components")
    shaped = model["v_template"] + model["shapedirs"][:, :, :betas.size] @ betas
    joints = model["J_regressor"] @ shaped
    weights = np.asarray(model["weights"], dtype=float)
    k = weights.shape[1]
    names = SMPL_JOINTS
    if segment_names is not None:
        if len(segment_names) != k:
            raise SMPLModelError(f"{source}: {len(segment_names)} segment names for {k} joints")
        names = tuple(segment_names)
    elif k > len(SMPL_JOINTS):
        parents = model.get("kintree_table")
        if parents is None:
            raise SMPLModelError(f"{source}: {k} joints but no kintree_table to merge the extra ones")
        parents = parents[0]
        merged = weights[:, :len(SMPL_JOINTS)].copy()
        for j in range(len(SMPL_JOINTS), k):
            a = j
            while a >= len(SMPL_JOINTS):
                a = int(parents[a])
            merged[:, a] += weights[:, j]
        weights = merged
        joints = joints[:len(SMPL_JOINTS)]
    y_to_z = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    return BodyMesh(vertices=shaped @ y_to_z.T, faces=model["f"], weights=weights,
                    segment_names=names, joints=joints @ y_to_z.T, source=source)
