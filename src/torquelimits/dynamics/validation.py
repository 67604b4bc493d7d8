"""Figures that check the dynamics stage against measurements and gait literature.

Pure functions over a :class:`~torquelimits.dynamics.shard.ClipDynamics`-like set of arrays:
support phases from the contact flags, the vertical force under each foot, the centre of
pressure that would balance the root wrench and whether it lies inside the support polygon,
and peak sagittal joint torques per support phase. Used by ``benchmarks/validation_figures.py``
(the table) and by the tests on the OpenSim walk.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import Delaunay

from torquelimits.dynamics.contacts import GroundPlane

__all__ = ["foot_sides", "support_phase", "foot_vertical_forces", "balancing_cop", "cop_inside_support",
           "peak_abs", "opensim_comparison"]

#: Segments of the left and right feet (canonical joints).
LEFT_FOOT = ("ankle_left", "toe_left")
RIGHT_FOOT = ("ankle_right", "toe_right")


def foot_sides(names: Sequence[str], contact_segments: NDArray[np.int64]) -> NDArray[np.int64]:
    """Side of each candidate contact point: 0 left foot, 1 right foot, -1 elsewhere (hands).

    Parameters
    ----------
    names : J segment names
    contact_segments : (C,) int, segment index of each candidate point

    Returns
    -------
    (C,) int
    """
    names = list(names)
    side = np.full(len(contact_segments), -1, dtype=np.int64)
    for c, j in enumerate(contact_segments):
        if names[j] in LEFT_FOOT:
            side[c] = 0
        elif names[j] in RIGHT_FOOT:
            side[c] = 1
    return side


def support_phase(active: NDArray[np.bool_], sides: NDArray[np.int64]) -> NDArray[np.str_]:
    """Per frame ``'flight'``, ``'single'`` (one foot) or ``'double'`` (both feet), from (T, C) flags."""
    left = active[:, sides == 0].any(axis=1)
    right = active[:, sides == 1].any(axis=1)
    return np.where(left & right, "double", np.where(left | right, "single", "flight"))


def foot_vertical_forces(forces: NDArray[np.float64], active: NDArray[np.bool_],
                         sides: NDArray[np.int64]) -> NDArray[np.float64]:
    """Vertical ground force under each foot, (T, 2) N (left, right), from (T, C, 3) point forces."""
    fz = np.where(active, np.nan_to_num(forces[..., 2]), 0.0)
    return np.stack([fz[:, sides == 0].sum(axis=1), fz[:, sides == 1].sum(axis=1)], axis=1)


def balancing_cop(root_wrench: NDArray[np.float64], root_position: NDArray[np.float64],
                  ground: GroundPlane) -> NDArray[np.float64]:
    """Point on the ground through which a single force would supply the root wrench, (T, 2) m.

    With the wrench ``(F, M)`` about the root ``r`` and the ground at height ``h`` below the
    root: ``M_x = (p_y - r_y) F_z - (h - r_z) F_y`` and ``M_y = (h - r_z) F_x - (p_x - r_x) F_z``
    (the free moment about Z is left to friction). NaN where ``F_z <= 0``.
    """
    force, moment = root_wrench[:, :3], root_wrench[:, 3:]
    h = ground.height + (root_position[:, :2] - ground.origin) @ ground.slope
    dz = h - root_position[:, 2]
    fz = np.where(force[:, 2] > 0.0, force[:, 2], np.nan)
    x = root_position[:, 0] + (dz * force[:, 0] - moment[:, 1]) / fz
    y = root_position[:, 1] + (moment[:, 0] + dz * force[:, 1]) / fz
    return np.stack([x, y], axis=1)


def cop_inside_support(cop: NDArray[np.float64], points: NDArray[np.float64],
                       active: NDArray[np.bool_], margin: float = 0.0) -> NDArray[np.float64]:
    """1.0 where ``cop`` lies in the convex hull of the active points' plan positions, else 0.0.

    Parameters
    ----------
    cop : (T, 2) m
    points : (T, C, 3) m, candidate contact points (world)
    active : (T, C) bool
    margin : float, m, tolerance outside the hull still counted inside

    Returns
    -------
    (T,) float: 1 inside, 0 outside, NaN without contact or without a finite CoP.
    """
    inside = np.full(len(cop), np.nan)
    for t in np.flatnonzero(active.any(axis=1) & np.isfinite(cop).all(axis=1)):
        xy = points[t, active[t], :2]
        if len(xy) >= 3:
            try:
                hull = Delaunay(xy)
            except Exception:  # collinear points (qhull): fall back to the distance test below
                hull = None
            if hull is not None and hull.find_simplex(cop[t]) >= 0:
                inside[t] = 1.0
                continue
        # Distance to the segments of the support (a point, a line, or outside a polygon).
        distance = _distance_to_points(cop[t], xy)
        inside[t] = float(distance <= margin)
    return inside


def _distance_to_points(p: NDArray[np.float64], xy: NDArray[np.float64]) -> float:
    """Distance from ``p`` to the union of segments between every pair of points ``xy``."""
    if len(xy) == 1:
        return float(np.linalg.norm(p - xy[0]))
    a, b = np.repeat(xy, len(xy), axis=0), np.tile(xy, (len(xy), 1))
    d = b - a
    length2 = np.einsum("ij,ij->i", d, d)
    s = np.clip(np.einsum("ij,ij->i", p - a, d) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + s[:, None] * d - p, axis=1)))


def peak_abs(values: NDArray[np.float64], mask: NDArray[np.bool_]) -> float:
    """Largest ``|values|`` over the frames in ``mask`` (NaN when none), ignoring NaN."""
    selected = np.abs(values[mask])
    selected = selected[np.isfinite(selected)]
    return float(selected.max()) if len(selected) else float("nan")


#: OpenSim gait2392 coordinates compared, and the canonical segment (without side) that carries each.
OPENSIM_COORDINATES = {"hip_flexion": "hip", "knee_angle": "knee", "ankle_angle": "ankle"}


def opensim_comparison(names: Sequence[str], joint_torques: NDArray[np.float64], active: NDArray[np.bool_],
                       forces: NDArray[np.float64], contact_segments: NDArray[np.int64],
                       reference, segment_rotations=None) -> dict[str, float]:
    """Figures of one run on the OpenSim walk against its plates and inverse dynamics.

    Parameters
    ----------
    names : J canonical segment names
    joint_torques : (T, J, 3) N·m, segment frames; forces (T, C, 3) N; active (T, C) bool
    contact_segments : (C,) int
    reference : DataFrame ``reference.parquet`` of ``../shared/mocap/opensim-walk`` (T rows);
        its axes are in the frames of the BVH file's segments
    segment_rotations : (J, 3, 3), the clip's ``meta["segment_rotations"]`` (canonical axes in
        the file segment's frame, ``ingest.retarget``), which carry the reference axes into
        the canonical segment frames; None: the frames are the same

    Returns
    -------
    dict: per side ``s`` in (left, right): ``contact_hit_s`` (share of plate-loaded frames
    with contact), ``false_contact_s`` (share of all frames with contact but an unloaded
    plate), ``fz_rms_pct_bw_s`` (rms error of the foot's vertical force, % of body weight);
    per coordinate ``c`` and side: ``corr_c_s`` (correlation with OpenSim's moment over the
    frames it covers) and ``peak_c_s``, ``reference_peak_c_s`` (largest |moment|, N·m/kg).
    """
    sides = foot_sides(names, contact_segments)
    fz = foot_vertical_forces(forces, active, sides)
    weight = float(reference["bodyweight_n"].iloc[0])
    mass = weight / 9.81
    out: dict[str, float] = {}
    for k, side in enumerate(("left", "right")):
        loaded = reference[f"fz_{side}"].to_numpy() > 50.0
        found = active[:, sides == k].any(axis=1)
        out[f"contact_hit_{side}"] = float(found[loaded].mean())
        out[f"false_contact_{side}"] = float((found & ~loaded).mean())
        out[f"fz_rms_pct_bw_{side}"] = float(np.sqrt(np.mean((fz[:, k] - reference[f"fz_{side}"]) ** 2))
                                             / weight * 100)
    covered = reference["id_hip_flexion_r"].notna().to_numpy()
    for coordinate, segment in OPENSIM_COORDINATES.items():
        for side, suffix in (("r", "right"), ("l", "left")):
            j = list(names).index(f"{segment}_{suffix}")
            axis = reference[[f"axis_{coordinate}_{side}_{a}" for a in "xyz"]].to_numpy()
            if segment_rotations is not None:  # v_canonical = Rᵀ v_file, as rows: v · R
                axis = axis @ np.asarray(segment_rotations[j], dtype=float)
            tau = np.einsum("ti,ti->t", joint_torques[:, j], axis)[covered]
            ident = reference[f"id_{coordinate}_{side}"].to_numpy()[covered]
            key = f"{coordinate}_{'right' if side == 'r' else 'left'}"
            out[f"corr_{key}"] = float(np.corrcoef(tau, ident)[0, 1])
            out[f"peak_{key}"] = float(np.abs(tau).max() / mass)
            out[f"reference_peak_{key}"] = float(np.abs(ident).max() / mass)
    return out
