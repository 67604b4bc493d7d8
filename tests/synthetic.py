"""Synthetic meshes and body-model files shared by the tests (made here, never downloaded)."""

from __future__ import annotations

import numpy as np
import trimesh

#: SMPL's kinematic tree (24 joints): the parent of each joint.
SMPL_PARENTS = np.r_[-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]


def grid_box(extents, divisions) -> trimesh.Trimesh:
    """Closed box surface centred at the origin with ``divisions[k]`` equal steps along axis k."""
    ext = np.asarray(extents, float)
    ticks = [np.linspace(-e / 2, e / 2, n + 1) for e, n in zip(ext, divisions)]
    vertices, faces = [], []
    for axis in range(3):
        u, v = [k for k in range(3) if k != axis]
        gu, gv = np.meshgrid(ticks[u], ticks[v], indexing="ij")
        for side in (-1.0, 1.0):
            p = np.zeros(gu.shape + (3,))
            p[..., u], p[..., v], p[..., axis] = gu, gv, side * ext[axis] / 2
            base = sum(len(x) for x in vertices)
            idx = base + np.arange(gu.size).reshape(gu.shape)
            a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
            tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
            pts = p.reshape(-1, 3)
            t = tris[0] - base
            normal = np.cross(pts[t[1]] - pts[t[0]], pts[t[2]] - pts[t[0]])
            if normal[axis] * side < 0:
                tris = tris[:, ::-1]
            vertices.append(pts)
            faces.append(tris)
    mesh = trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=True)
    assert mesh.is_watertight and mesh.volume > 0
    return mesh


def synthetic_smpl(n_shape: int = 10) -> dict[str, np.ndarray]:
    """An SMPL-layout model: a closed 0.3 x 1.7 x 0.2 m box (Y up), 24 joints along it,
    one-hot skinning weights, a regressor averaging 4 vertices per joint, and one shape
    direction (beta 0 makes the body taller)."""
    box = trimesh.creation.box(extents=[0.3, 1.7, 0.2])
    for _ in range(3):
        box = box.subdivide()
    v = np.array(box.vertices)
    rng = np.random.default_rng(1)
    joints = np.column_stack([rng.uniform(-0.1, 0.1, 24), np.linspace(0.8, -0.8, 24), np.zeros(24)])
    joints[1], joints[2] = [0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]  # left/right hip fix the facing
    nearest = np.argmin(np.linalg.norm(v[:, None] - joints[None], axis=2), axis=1)
    regressor = np.zeros((24, len(v)))
    for j in range(24):
        regressor[j, np.argsort(np.linalg.norm(v - joints[j], axis=1))[:4]] = 0.25
    shapedirs = np.zeros((len(v), 3, n_shape))
    shapedirs[:, 1, 0] = 0.05 * v[:, 1]
    return dict(v_template=v, shapedirs=shapedirs, J_regressor=regressor, weights=np.eye(24)[nearest],
                f=np.array(box.faces, dtype=np.int64), kintree_table=np.vstack([SMPL_PARENTS, np.arange(24)]))
