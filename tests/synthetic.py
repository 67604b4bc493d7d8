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


#: Joint positions (m) of the synthetic SMPL body in its Y-up template, SMPL's joint order
#: (+X the subject's left, facing +Z): hips, knees, ankles and spine like an adult's, arms
#: hanging inside the 0.3 m wide box, toes forward on the front face.
SMPL_TEST_JOINTS = np.array([
    [0, 0.05, 0], [0.08, -0.03, 0], [-0.08, -0.03, 0], [0, 0.15, 0], [0.09, -0.42, 0], [-0.09, -0.42, 0],
    [0, 0.27, 0], [0.09, -0.78, 0], [-0.09, -0.78, 0], [0, 0.33, 0], [0.09, -0.82, 0.1], [-0.09, -0.82, 0.1],
    [0, 0.52, 0], [0.05, 0.46, 0], [-0.05, 0.46, 0], [0, 0.62, 0], [0.13, 0.45, 0], [-0.13, 0.45, 0],
    [0.14, 0.17, 0], [-0.14, 0.17, 0], [0.14, -0.08, 0], [-0.14, -0.08, 0], [0.14, -0.15, 0], [-0.14, -0.15, 0]])


def _surface_regressor(v: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Weights (len(v),) on box-surface vertices that average exactly to ``target``: bilinear
    on the front (z = +0.1) face's grid, and half of it mirrored on the back face when the
    target lies mid-depth (z = 0)."""
    weights = np.zeros(len(v))
    faces = [(0.1, 1.0)] if target[2] > 0.05 else [(0.1, 0.5), (-0.1, 0.5)]
    for z, share in faces:
        on = np.flatnonzero(np.abs(v[:, 2] - z) < 1e-9)
        xs, ys = np.unique(v[on, 0]), np.unique(v[on, 1])
        i = int(np.clip(np.searchsorted(xs, target[0]) - 1, 0, len(xs) - 2))
        k = int(np.clip(np.searchsorted(ys, target[1]) - 1, 0, len(ys) - 2))
        a = (target[0] - xs[i]) / (xs[i + 1] - xs[i])
        b = (target[1] - ys[k]) / (ys[k + 1] - ys[k])
        for x, wx in ((xs[i], 1 - a), (xs[i + 1], a)):
            for y, wy in ((ys[k], 1 - b), (ys[k + 1], b)):
                vertex = on[np.flatnonzero((np.abs(v[on, 0] - x) < 1e-9) & (np.abs(v[on, 1] - y) < 1e-9))[0]]
                weights[vertex] += share * wx * wy
    return weights


def synthetic_smpl(n_shape: int = 10) -> dict[str, np.ndarray]:
    """An SMPL-layout model: a closed 0.3 x 1.7 x 0.2 m box (Y up), 24 joints at human-like
    places (:data:`SMPL_TEST_JOINTS`, regressed exactly from surface vertices), one-hot
    skinning weights to the nearest joint, and one shape direction (beta 0 makes the body
    taller)."""
    box = trimesh.creation.box(extents=[0.3, 1.7, 0.2])
    for _ in range(3):
        box = box.subdivide()
    v = np.array(box.vertices)
    joints = SMPL_TEST_JOINTS
    nearest = np.argmin(np.linalg.norm(v[:, None] - joints[None], axis=2), axis=1)
    regressor = np.stack([_surface_regressor(v, p) for p in joints])
    assert np.allclose(regressor @ v, joints, atol=1e-12)
    shapedirs = np.zeros((len(v), 3, n_shape))
    shapedirs[:, 1, 0] = 0.05 * v[:, 1]
    return dict(v_template=v, shapedirs=shapedirs, J_regressor=regressor, weights=np.eye(24)[nearest],
                f=np.array(box.faces, dtype=np.int64), kintree_table=np.vstack([SMPL_PARENTS, np.arange(24)]))
