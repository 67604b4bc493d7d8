"""Ground contacts: ground height, contact detection, friction pyramids, contact Jacobian.

World frame is Z up (see ``docs/conventions.md``); the ground is a plane estimated per clip
(:func:`estimate_ground`), because corpora are not all calibrated to ``z = 0`` and not all
capture floors are level. Its tilt is at most a few degrees, so heights are measured along Z
and the friction pyramids keep the normal ``n = +Z`` (the error in the cone is below 1 %).
The body mesh's sole does not sit where the subject's sole sits, and not by the same amount
at heel and ball, so each sole point can be tested against its own planted height above that
plane (:func:`sole_offsets`).

Over 400 lines: the ground, the sole offsets and the contact test are one chain of decisions
on the same point heights and speeds, and the pyramid and contact Jacobian are the contact
model the QP takes; splitting them would scatter one contact model. How the per-frame test
becomes contact events in time (hysteresis, touch-down) is :mod:`~torquelimits.dynamics.contact_events`.

Friction model (issue 4): each contact ``c`` has a pyramid basis
``B_c = [n, d_1, ..., d_k]`` (3, 1 + k) and coefficients ``lambda_c >= 0`` with
``sum_i lambda_{c,i} <= mu * lambda_{c,0}``, so that ``f_c = B_c lambda_c``. The tangential
directions are ``d_i = (cos(2 pi i / k), sin(2 pi i / k), 0)``, ``i = 0..k-1``; for ``k = 4``
this is exactly the issue's ``[n, t1, t2, -t1, -t2]`` with ``t1 = +X`` and ``t2 = +Y``. The
admissible forces then form the cone over the regular k-gon inscribed in the friction circle
of radius ``mu * f_n`` (for k = 4: ``|f_x| + |f_y| <= mu f_z``), i.e. a conservative
(inner) approximation of Coulomb's cone.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from torquelimits.core.config import config_section

__all__ = [
    "PyramidBasis",
    "GroundPlane",
    "estimate_ground",
    "sole_offsets",
    "detect_contacts",
    "pyramid_basis",
    "contact_jacobian",
]

#: Keyword defaults: the config schema's ``contacts`` section (the one place defaults live).
_CONTACTS = config_section("contacts")
#: Fewest planted frames from which a height is estimated (the ground's percentile, a sole
#: point's planted height); with fewer, the estimate falls back (all frames; no offset). A
#: running foot is flat and still on only 6-9 frames of a stance at 120 Hz (CMU 09_03), so 10
#: left a one-stride run without planted heights (docs/decisions.md, "Flights and touch-down").
MIN_PLANTED_FRAMES = 5


class GroundPlane(NamedTuple):
    """The ground of one clip: ``z = height + slope · (xy - origin)``, world frame, m.

    Attributes
    ----------
    height : float, m, ground height at ``origin``
    slope : (2,) float, dz/dx and dz/dy (dimensionless)
    origin : (2,) float, m, the xy point the slope is taken about
    """

    height: float
    slope: NDArray[np.float64]
    origin: NDArray[np.float64]

    @classmethod
    def level(cls, height: float) -> "GroundPlane":
        """A horizontal ground at ``height`` (m)."""
        return cls(float(height), np.zeros(2), np.zeros(2))

    def height_above(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Height (m) of world points (..., 3) above the plane, measured along Z."""
        points = np.asarray(points, dtype=np.float64)
        return points[..., 2] - self.height - (points[..., :2] - self.origin) @ self.slope


def estimate_ground(
    points_world: NDArray[np.float64],
    point_velocity: NDArray[np.float64],
    speed_tol: float = _CONTACTS["speed_tol"],
    percentile: float = _CONTACTS["ground_percentile"],
) -> GroundPlane:
    """Estimate one clip's ground plane from its candidate contact points.

    Corpora are not all calibrated to z = 0, and not all floors are level in the capture
    volume (``docs/decisions.md``, "Dynamics: contacts"), so the ground is a plane fitted per clip:

    1. per frame, the lowest candidate point, kept when it is (nearly) still (``speed_tol``):
       these are planted points, so flight phases and swinging feet drop out;
    2. a first level estimate: the ``percentile``-th percentile of their heights (a low
       percentile rejects the few frames in which marker glitches or mesh interpenetration push
       a point far below the floor, and its bias, about 1.6 noise standard deviations at 5 %,
       is a few millimetres for optical mocap);
    3. three rounds of a least-squares plane through the planted points within -5/+3 cm of the
       current plane (rolling heels and toes sit a little above it), then the plane is lowered
       to the same percentile of their residuals, as in step 2.
    The slope is fitted only along plan directions in which the planted points extend over
    0.5 m (a walk fixes it along the walk, not across it; a subject standing in place says
    nothing about tilt); a fitted tilt above 5° is not a floor and falls back to level.

    Parameters
    ----------
    points_world : ndarray, shape (T, P, 3)
        World positions (m) of the P candidate contact points in each of T frames.
    point_velocity : ndarray, shape (T, P, 3)
        Their velocities (m/s).
    speed_tol : float, default config ``contacts.speed_tol``
        Speed (m/s) below which a lowest point counts as planted.
    percentile : float, default config ``contacts.ground_percentile``
        Percentile in [0, 100] used for the plane's offset.

    Returns
    -------
    GroundPlane

    Raises
    ------
    ValueError
        If the arrays are not (T, P, 3) with T, P >= 1, contain a non-finite value, or
        ``percentile`` is outside [0, 100].
    """
    points, velocity = _checked_points(points_world, point_velocity)
    if points.shape[0] < 1 or points.shape[1] < 1:
        raise ValueError(f"points_world must have shape (T, P, 3) with T, P >= 1, got {points.shape}")
    if not 0.0 <= percentile <= 100.0:
        raise ValueError(f"percentile must lie in [0, 100], got {percentile}")
    frames = np.arange(points.shape[0])
    lowest = np.argmin(points[..., 2], axis=1)
    sample = points[frames, lowest]
    planted = np.einsum("ti,ti->t", velocity[frames, lowest], velocity[frames, lowest]) <= speed_tol**2
    if planted.sum() >= MIN_PLANTED_FRAMES:
        sample = sample[planted]
    ground = GroundPlane.level(np.percentile(sample[:, 2], percentile))
    if len(sample) < 3:
        return ground
    origin = sample[:, :2].mean(axis=0)
    # Plan directions along which the planted points extend over 0.5 m (4 standard deviations):
    # only there is a slope observable (a walk fixes it along the walk, not across it).
    _, sigma, axes = np.linalg.svd(sample[:, :2] - origin, full_matrices=False)
    axes = axes[4.0 * sigma / np.sqrt(len(sample)) >= 0.5]
    if len(axes) == 0:
        return ground
    for _ in range(3):
        residual = ground.height_above(sample)
        inliers = (residual > -0.05) & (residual < 0.03)
        if inliers.sum() < 3:
            break
        design = np.column_stack([(sample[inliers, :2] - origin) @ axes.T, np.ones(inliers.sum())])
        coef, *_ = np.linalg.lstsq(design, sample[inliers, 2], rcond=None)
        ground = GroundPlane(float(coef[-1]), axes.T @ coef[:-1], origin)
        ground = ground._replace(height=ground.height + float(np.percentile(ground.height_above(sample[inliers]),
                                                                              percentile)))
    if np.hypot(*ground.slope) > np.tan(np.deg2rad(5.0)):
        return GroundPlane.level(np.percentile(sample[:, 2], percentile))
    return ground


def _checked_points(points_world: NDArray[np.float64], point_velocity: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points and velocities as float arrays; ValueError unless finite (T, P, 3) of one shape."""
    points = np.asarray(points_world, dtype=np.float64)
    velocity = np.asarray(point_velocity, dtype=np.float64)
    if points.ndim != 3 or points.shape[2] != 3:
        raise ValueError(f"points_world must have shape (T, P, 3), got {points.shape}")
    if velocity.shape != points.shape:
        raise ValueError(
            f"point_velocity shape {velocity.shape} != points_world shape {points.shape}"
        )
    for name, array in (("points_world", points), ("point_velocity", velocity)):
        if not np.all(np.isfinite(array)):
            bad = np.flatnonzero(~np.all(np.isfinite(array), axis=(1, 2)))
            raise ValueError(
                f"{name} has non-finite values in {bad.size} frame(s), first at frame {bad[0]}"
            )
    return points, velocity


def sole_offsets(
    points_world: NDArray[np.float64],
    point_velocity: NDArray[np.float64],
    ground: GroundPlane | float,
    groups: NDArray[np.int64],
    speed_tol: float = _CONTACTS["speed_tol"],
    height_tol: float = _CONTACTS["height_tol"],
    max_offset: float = _CONTACTS["sole_offset_max"],
    percentile: float = _CONTACTS["ground_percentile"],
) -> NDArray[np.float64]:
    """Planted height of each sole point above the clip's ground plane.

    The mesh's sole sits a few centimetres off the subject's (shoe, heel pad, the fit of the
    mesh to the skeleton), and by different amounts at heel and ball, while the ground plane
    sits at the lowest planted point. So each sole point gets its own reference height: its
    low (``percentile``) height above the ground over the frames in which its foot is *flat and still*,
    i.e. every point of its group (one foot) moves slower than ``speed_tol`` and the group's
    lowest point is within ``height_tol`` of the ground. That is the kinematic analogue of a
    marker's height in a standing calibration trial, taken from the clip itself (as Starke &
    Clayton 2015, PeerJ 3:e783, take each hoof marker's stance height from the trial). Frames
    in which only part of a foot is planted (heel strike, push-off, a toe-strike runner's
    stance) or the foot is lifted (a held swing foot) are not used, so a point that is never
    on the floor does not get a lifted "planted" height. The height taken is the ``percentile``
    of those frames, the statistic of :func:`estimate_ground`, so a point as low as the
    ground's lowest gets about 0. An offset larger than ``max_offset`` in magnitude means the
    foot was not flat on this floor (standing on the toes, a step): that point gets none (NaN),
    as do the points of a foot flat on fewer than :data:`MIN_PLANTED_FRAMES` frames and those
    with ``groups`` -1 (hands); :func:`detect_contacts` tests them against the plane.

    Parameters
    ----------
    points_world, point_velocity : ndarray, shape (T, P, 3)
        World positions (m) and velocities (m/s) of the P candidate points.
    ground : GroundPlane or float
        The clip's ground (:func:`estimate_ground`); a float is a level ground at that height (m).
    groups : ndarray of int, shape (P,)
        Foot of each point (0, 1, ...: the points of one rigid sole); -1: no offset.
    speed_tol : float, default config ``contacts.speed_tol``
        Speed (m/s) below which a point counts as still.
    height_tol : float, default config ``contacts.height_tol``
        Height (m) above the ground within which a flat foot's lowest point must be.
    max_offset : float, default config ``contacts.sole_offset_max``
        Largest offset magnitude (m) accepted.
    percentile : float, default config ``contacts.ground_percentile``
        Percentile in [0, 100] of a point's flat-foot heights taken as its planted height.

    Returns
    -------
    ndarray, shape (P,)
        Planted heights (m) above the ground, NaN where none was found; the ``offsets`` of
        :func:`detect_contacts`.

    Raises
    ------
    ValueError
        On mismatched shapes, non-finite values or negative tolerances.
    """
    points, velocity = _checked_points(points_world, point_velocity)
    groups = np.asarray(groups, dtype=np.int64)
    if groups.shape != (points.shape[1],):
        raise ValueError(f"groups must have shape ({points.shape[1]},), got {groups.shape}")
    if not (speed_tol >= 0.0 and height_tol >= 0.0 and max_offset >= 0.0):
        raise ValueError(f"speed_tol, height_tol and max_offset must be >= 0, got "
                         f"{speed_tol}, {height_tol}, {max_offset}")
    if not 0.0 <= percentile <= 100.0:
        raise ValueError(f"percentile must lie in [0, 100], got {percentile}")
    if not isinstance(ground, GroundPlane):
        ground = GroundPlane.level(ground)
    height = ground.height_above(points)  # (T, P)
    still = np.einsum("tpi,tpi->tp", velocity, velocity) <= speed_tol * speed_tol
    offsets = np.full(points.shape[1], np.nan)
    for group in np.unique(groups[groups >= 0]):
        members = groups == group
        flat = still[:, members].all(axis=1) & (height[:, members].min(axis=1) <= height_tol)
        if flat.sum() < MIN_PLANTED_FRAMES:
            continue
        planted = np.percentile(height[flat][:, members], percentile, axis=0)
        offsets[members] = np.where(np.abs(planted) <= max_offset, planted, np.nan)
    return offsets


def detect_contacts(
    points_world: NDArray[np.float64],
    point_velocity: NDArray[np.float64],
    ground: GroundPlane | float,
    height_tol: float = _CONTACTS["height_tol"],
    speed_tol: float = _CONTACTS["speed_tol"],
    vertical_speed_tol: float | None = None,
    offsets: NDArray[np.float64] | None = None,
    offset_height_tol: float | None = None,
) -> NDArray[np.bool_]:
    """Flag candidate points that touch the ground: low and (nearly) still.

    A point is in contact when its height above the ground plane is ``<= height_tol``
    (points below the ground count as in contact), or, for a point with a planted height
    ``offsets`` (:func:`sole_offsets`), its height above that is ``<= offset_height_tol``, and
    its 3-D speed is ``<= speed_tol``; with
    ``vertical_speed_tol``, its horizontal speed is ``<= speed_tol`` and its vertical speed
    ``|v_z| <= vertical_speed_tol`` instead (the release test of :func:`hysteresis`: a loaded
    foot at touch-down and push-off moves mostly vertically while its filtered velocity
    decays or builds up).

    The default thresholds (config ``contacts``) and their sources are in ``docs/decisions.md``.

    Parameters
    ----------
    points_world : ndarray, shape (T, P, 3)
        World positions (m) of P candidate points in T frames.
    point_velocity : ndarray, shape (T, P, 3)
        World linear velocities (m/s) of the same points.
    ground : GroundPlane or float
        The clip's ground (:func:`estimate_ground`); a float is a level ground at that height (m).
    height_tol : float, default config ``contacts.height_tol``
        Maximum height (m) above the ground for contact; must be >= 0.
    speed_tol : float, default config ``contacts.speed_tol``
        Maximum speed (m/s) for contact (the horizontal speed when ``vertical_speed_tol`` is
        given); must be >= 0.
    vertical_speed_tol : float or None
        Maximum vertical speed (m/s); None: ``speed_tol`` bounds the 3-D speed.
    offsets : ndarray, shape (P,), or None
        Each point's planted height (m) above the ground (:func:`sole_offsets`); NaN (or
        None for all): the point is tested against the plane.
    offset_height_tol : float or None
        Maximum height (m) above its planted height for a point with an offset; None:
        ``height_tol``. It can be smaller than ``height_tol``: that one also absorbs the mesh
        sole's offset and the ground estimate's bias, which the planted height measures.

    Returns
    -------
    ndarray of bool, shape (T, P)
        True where the point is in contact.

    Raises
    ------
    ValueError
        On mismatched shapes, non-finite values or negative tolerances.
    """
    points, velocity = _checked_points(points_world, point_velocity)
    if not isinstance(ground, GroundPlane):
        ground = GroundPlane.level(ground)
    if not np.isfinite(ground.height):
        raise ValueError(f"ground height must be finite, got {ground.height}")
    offset_height_tol = height_tol if offset_height_tol is None else offset_height_tol
    if not (height_tol >= 0.0 and speed_tol >= 0.0 and offset_height_tol >= 0.0):
        raise ValueError(
            f"height_tol, speed_tol and offset_height_tol must be >= 0, got {height_tol}, {speed_tol}, "
            f"{offset_height_tol}"
        )
    height = ground.height_above(points)
    if offsets is None:
        near_ground = height <= height_tol
    else:
        offsets = np.asarray(offsets, dtype=np.float64)
        if offsets.shape != (points.shape[1],) or np.any(np.isinf(offsets)):
            raise ValueError(f"offsets must have shape ({points.shape[1]},) and no infinity, got {offsets.shape}")
        planted = np.isfinite(offsets)
        near_ground = np.where(planted, height - np.where(planted, offsets, 0.0) <= offset_height_tol,
                               height <= height_tol)
    # Compare squared speeds: same decision, no square root over every point.
    if vertical_speed_tol is None:
        slow = np.einsum("tpi,tpi->tp", velocity, velocity) <= speed_tol * speed_tol
    else:
        horizontal = velocity[..., 0] ** 2 + velocity[..., 1] ** 2
        slow = (horizontal <= speed_tol * speed_tol) & (np.abs(velocity[..., 2]) <= vertical_speed_tol)
    return near_ground & slow


class PyramidBasis(NamedTuple):
    """Friction pyramid of one contact in world axes.

    Attributes
    ----------
    directions : ndarray, shape (3, 1 + sides)
        Columns ``[n, d_1, ..., d_sides]``: unit normal (+Z) then unit tangential
        directions; ``f = directions @ lam``.
    friction_row : ndarray, shape (1 + sides,)
        ``[mu, -1, ..., -1]``: the friction constraint is ``friction_row @ lam >= 0``,
        together with ``lam >= 0``.
    mu : float
        Friction coefficient.
    """

    directions: NDArray[np.float64]
    friction_row: NDArray[np.float64]
    mu: float


def pyramid_basis(mu: float = _CONTACTS["mu"], sides: int = _CONTACTS["sides"]) -> PyramidBasis:
    """Friction pyramid basis ``B = [n, d_1, ..., d_sides]`` for a ground with normal +Z.

    ``d_i = (cos(2 pi (i-1) / sides), sin(2 pi (i-1) / sides), 0)``; for ``sides = 4``
    this is ``[n, t1, t2, -t1, -t2]`` with ``t1 = +X``, ``t2 = +Y`` (issue 4). Forces
    ``f = B lam`` with ``lam >= 0`` and ``sum(lam[1:]) <= mu lam[0]`` fill the cone over the
    regular polygon inscribed in the Coulomb friction circle.

    Parameters
    ----------
    mu : float, default 1.0
        Coulomb friction coefficient (dimensionless), >= 0.
    sides : int, default 4
        Number of tangential directions (pyramid sides), >= 3 (fewer cannot span the
        tangent plane with non-negative coefficients).

    Returns
    -------
    PyramidBasis
        ``directions`` (3, 1 + sides) and ``friction_row`` (1 + sides,).

    Raises
    ------
    ValueError
        If ``mu`` is negative or not finite, or ``sides`` < 3.
    """
    if not (np.isfinite(mu) and mu >= 0.0):
        raise ValueError(f"friction coefficient mu must be finite and >= 0, got {mu}")
    if int(sides) != sides or sides < 3:
        raise ValueError(f"pyramid sides must be an integer >= 3, got {sides}")
    sides = int(sides)
    angles = 2.0 * np.pi * np.arange(sides) / sides
    directions = np.zeros((3, 1 + sides))
    directions[2, 0] = 1.0
    directions[0, 1:] = np.cos(angles)
    directions[1, 1:] = np.sin(angles)
    # Exact zeros/ones for the axis-aligned directions (cos(pi/2) is 6e-17, not 0).
    directions[np.abs(directions) < 1e-15] = 0.0
    friction_row = np.full(1 + sides, -1.0)
    friction_row[0] = mu
    return PyramidBasis(directions=directions, friction_row=friction_row, mu=float(mu))


def contact_jacobian(
    contact_points: NDArray[np.float64],
    root_position: NDArray[np.float64],
    basis: PyramidBasis | NDArray[np.float64],
) -> NDArray[np.float64]:
    """Map stacked pyramid coefficients to the wrench they exert about the root.

    A ground force ``f`` at world point ``p`` contributes ``(f, (p - p_root) x f)`` to the
    root wrench (force, moment about the root joint origin, world axes), the same
    convention as RNEA's ``root_wrench``. With ``f_c = B lam_c``:
    ``G[:, :, c K:(c+1) K] = [B; [r_c]_x B]``, ``r_c = p_c - p_root``, ``K = 1 + sides``.

    Parameters
    ----------
    contact_points : ndarray, shape (T, C, 3)
        World positions (m) of C contact points per frame.
    root_position : ndarray, shape (T, 3)
        World position (m) of the root joint origin.
    basis : PyramidBasis or ndarray of shape (3, K)
        Pyramid directions, from :func:`pyramid_basis`.

    Returns
    -------
    ndarray, shape (T, 6, K * C)
        Contact Jacobian G; columns are contact-major (contact c owns ``c K .. c K + K - 1``).
        Force rows in N per unit lam, moment rows in N·m per unit lam.

    Raises
    ------
    ValueError
        On mismatched shapes.
    """
    directions = np.asarray(
        basis.directions if isinstance(basis, PyramidBasis) else basis, dtype=np.float64
    )
    points = np.asarray(contact_points, dtype=np.float64)
    root = np.asarray(root_position, dtype=np.float64)
    if directions.ndim != 2 or directions.shape[0] != 3:
        raise ValueError(f"basis directions must have shape (3, K), got {directions.shape}")
    if points.ndim != 3 or points.shape[2] != 3:
        raise ValueError(f"contact_points must have shape (T, C, 3), got {points.shape}")
    if root.shape != (points.shape[0], 3):
        raise ValueError(
            f"root_position must have shape ({points.shape[0]}, 3), got {root.shape}"
        )
    n_frames, n_contacts = points.shape[:2]
    n_coeffs = directions.shape[1]
    arms = points - root[:, None, :]  # (T, C, 3)
    forces = np.broadcast_to(directions.T, (n_frames, n_contacts, n_coeffs, 3))
    moments = np.cross(arms[:, :, None, :], forces)  # (T, C, K, 3)
    wrench_columns = np.concatenate([forces, moments], axis=-1)  # (T, C, K, 6)
    return np.ascontiguousarray(
        wrench_columns.reshape(n_frames, n_contacts * n_coeffs, 6).transpose(0, 2, 1)
    )
