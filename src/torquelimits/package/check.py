"""Check a torque trajectory against a package: ``torquelimits check PACKAGE TORQUES``.

TORQUES is a Parquet or CSV file in long form, one row per frame and joint:

==========  ==========  =============================================================
column      unit        meaning
==========  ==========  =============================================================
joint       text        package joint name (``torquelimits info`` lists them), or a
                        name mapped onto one with ``--joint-map``
angle       rad         hinge: flexion angle in the package's convention; ball: |rotation|
velocity    rad/s       d(angle)/dt (hinge) or |angular velocity| (ball)
torque      N m         hinge: signed, positive = flexion; ball: magnitude
time        s           optional; else ``frame`` (optional); else the row number
==========  ==========  =============================================================

numpy and pyarrow only (the consumer install).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from torquelimits.package.load import TorqueLimits

REQUIRED = ("joint", "angle", "velocity", "torque")
NUMERIC = ("angle", "velocity", "torque", "time", "frame")
#: Bad cells named in one error (row order); the rest are counted.
MAX_BAD_CELLS = 20


class TorqueFileError(ValueError):
    """A torque file that cannot be checked; the message names file, column and row."""


@dataclass
class Trajectory:
    """Per-joint arrays of a torque file (rows in file order; ``row`` is 1-based)."""

    time: np.ndarray
    time_label: str
    angle: np.ndarray
    velocity: np.ndarray
    torque: np.ndarray
    row: np.ndarray


@dataclass
class JointCheck:
    """Outcome for one joint; fractions of its frames, excess in N m (0 when never outside)."""

    joint: str
    frames: int
    outside_data: float
    outside_hard: float | None
    worst_excess_nm: float
    worst_time: float | None
    worst_angle: float | None
    worst_velocity: float | None
    worst_limit: str | None
    hard_worst_excess_nm: float | None = None
    time_label: str = "time (s)"
    series: dict[str, np.ndarray] = field(default_factory=dict, repr=False)


def read_torque_table(path: Path) -> dict[str, np.ndarray]:
    """Columns of a Parquet or CSV file as arrays (CSV chosen by the ``.csv`` suffix)."""
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise TorqueFileError(f"{path}: no such file")
    csv = path.suffix.lower() in (".csv", ".txt")
    try:
        if csv:
            # Only an empty cell is empty ("NaN", "NA" stay what they say, for the error to quote).
            options = pcsv.ConvertOptions(column_types={"joint": pa.string()}, null_values=[""])
            table = pcsv.read_csv(path, convert_options=options)
        else:
            table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as error:
        raise TorqueFileError(f"{path}: cannot read as {'CSV' if path.suffix.lower() == '.csv' else 'Parquet'} "
                              f"({error})") from None
    # A CSV column with empty cells keeps them as None (told apart from a written NaN); a
    # Parquet null is NaN (as pandas writes NaN).
    return {name: np.array(column.to_pylist(), dtype=object) if csv and column.null_count
            else column.to_numpy(zero_copy_only=False)
            for name, column in zip(table.column_names, table.columns)}


def plain_number(value: Any) -> str:
    """A cell as a person reads it: ``NaN``, ``inf``, ``1.5``, ``'x'``, ``an empty cell``."""
    if value is None or value == "":
        return "an empty cell"
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, str):
        try:
            value = float(value)  # "NaN", "inf" written as text in a column that has text
        except ValueError:
            return repr(value)
    if isinstance(value, float):
        return "NaN" if np.isnan(value) else ("inf" if value > 0 else "-inf") if np.isinf(value) else f"{value:g}"
    return repr(value)


def _finite_or_none(value: Any) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if np.isfinite(number) else None


def _numeric(name: str, values: np.ndarray, bad: list[tuple[int, str]]) -> tuple[np.ndarray, int]:
    """A column as floats, and the count of its cells that are not finite numbers; the first
    :data:`MAX_BAD_CELLS` of those go to ``bad`` as (row index, message)."""
    try:
        out = values.astype(float)
    except (TypeError, ValueError):
        numbers = [_finite_or_none(v) for v in values]
        out = np.array([np.nan if v is None else v for v in numbers], dtype=float)
    wrong = np.flatnonzero(~np.isfinite(out))
    bad += [(int(i), f"column {name!r} row {i + 1}: {plain_number(values[i])} is not a finite number")
            for i in wrong[:MAX_BAD_CELLS]]
    return out, len(wrong)


def _raise_bad_cells(path: Path, bad: list[tuple[int, str]], count: int, note: str = "") -> None:
    """One error naming the first :data:`MAX_BAD_CELLS` bad cells in row order, then the rest's count."""
    if not count:
        return
    shown = [message for _, message in sorted(bad)[:MAX_BAD_CELLS]]
    more = [f"and {count - len(shown)} more"] if count > len(shown) else []
    raise TorqueFileError(f"{path}: {count} bad cell(s){note}:\n  " + "\n  ".join(shown + more))


def read_trajectories(path: Path, joints: list[str], joint_map: Mapping[str, str] | None = None
                      ) -> dict[str, Trajectory]:
    """Validate a torque file and split it by joint.

    Parameters
    ----------
    path : Path
    joints : list of str
        The package's joint names.
    joint_map : mapping, optional
        File joint name -> package joint name.

    Returns
    -------
    dict joint -> Trajectory, in the package's joint order
    """
    path = Path(path)
    columns = read_torque_table(path)
    missing = [c for c in REQUIRED if c not in columns]
    if missing:
        raise TorqueFileError(f"{path}: missing column(s) {missing}; have {sorted(columns)}; "
                              f"needed: {list(REQUIRED)} (see `torquelimits check --help`)")
    n = len(columns["joint"])
    if n == 0:
        raise TorqueFileError(f"{path}: no rows")
    names = np.array([str(j) for j in columns["joint"]], dtype=object)
    if joint_map:
        names = np.array([joint_map.get(j, j) for j in names], dtype=object)
    bad: list[tuple[int, str]] = []
    unknown = np.flatnonzero(~np.isin(names, np.array(joints, dtype=object)))
    for i in unknown[:MAX_BAD_CELLS]:
        given = columns["joint"][i]
        shown = "an empty cell" if given is None else repr(str(given))
        mapped = f" (mapped to {names[i]!r})" if joint_map and names[i] != str(given) else ""
        bad.append((int(i), f"column 'joint' row {i + 1}: unknown joint {shown}{mapped}"))
    values, count = {}, len(unknown)
    for c in NUMERIC:
        if c in columns:
            values[c], wrong = _numeric(c, columns[c], bad)
            count += wrong
    note = (f" (package joints: {', '.join(joints)}; use --joint-map FILE=PACKAGE)" if len(unknown) else "")
    _raise_bad_cells(path, bad, count, note)
    if "time" in values:
        time, label = values["time"], "time (s)"
    elif "frame" in values:
        time, label = values["frame"], "frame"
    else:
        time, label = np.arange(1, n + 1, dtype=float), "row"
    rows = np.arange(1, n + 1)
    out: dict[str, Trajectory] = {}
    for joint in joints:
        sel = names == joint
        if sel.any():
            out[joint] = Trajectory(time[sel], label, values["angle"][sel], values["velocity"][sel],
                                    values["torque"][sel], rows[sel])
    return out


def check_joint(limits: TorqueLimits, joint: str, traj: Trajectory, sex: str = "male") -> JointCheck:
    """Fractions outside the data-driven range and the Anderson bound, and the worst excess."""
    upper = limits.upper(joint, traj.angle, traj.velocity)
    hinge = limits.kind(joint) == "hinge"
    lower = limits.lower(joint, traj.angle, traj.velocity) if hinge else np.full_like(upper, -np.inf)
    excess_up = traj.torque - upper
    excess_low = lower - traj.torque
    excess = np.maximum(np.maximum(excess_up, excess_low), 0.0)
    outside = excess > 0
    worst = int(np.argmax(excess))
    result = JointCheck(joint=joint, frames=len(traj.torque), outside_data=float(outside.mean()),
                        outside_hard=None, worst_excess_nm=float(excess[worst]),
                        worst_time=None, worst_angle=None, worst_velocity=None, worst_limit=None,
                        time_label=traj.time_label,
                        series={"time": traj.time, "torque": traj.torque, "upper": upper,
                                "lower": lower if hinge else None})
    if outside.any():
        result.worst_time = float(traj.time[worst])
        result.worst_angle = float(traj.angle[worst])
        result.worst_velocity = float(traj.velocity[worst])
        result.worst_limit = "upper" if excess_up[worst] >= excess_low[worst] else "lower"
    hard = limits.hard_limits(joint, traj.angle, traj.velocity, sex=sex)
    if hard is not None:
        hard_excess = np.maximum(np.maximum(traj.torque - hard[1], hard[0] - traj.torque), 0.0)
        result.outside_hard = float((hard_excess > 0).mean())
        result.hard_worst_excess_nm = float(hard_excess.max())
        result.series["hard_lower"], result.series["hard_upper"] = hard
    return result


def check_file(limits: TorqueLimits, path: Path, joint_map: Mapping[str, str] | None = None,
               sex: str = "male", progress: Callable[[str], Any] | None = None) -> list[JointCheck]:
    """:func:`check_joint` for every joint present in a torque file."""
    trajectories = read_trajectories(path, limits.joints, joint_map)
    results = []
    for k, (joint, traj) in enumerate(trajectories.items(), start=1):
        if progress:
            progress(f"[{k}/{len(trajectories)}] {joint}: {len(traj.torque)} frames")
        results.append(check_joint(limits, joint, traj, sex))
    return results


def format_results(results: list[JointCheck]) -> str:
    """Plain-text table of :func:`check_file` results."""
    header = (f"{'joint':<16} {'frames':>8} {'outside data':>13} {'outside hard':>13} "
              f"{'worst excess N m':>17}  where")
    lines = [header, "-" * len(header)]
    for r in results:
        hard = "n/a" if r.outside_hard is None else f"{r.outside_hard:.2%}"
        where = "-"
        if r.worst_limit is not None:
            side = "above the upper" if r.worst_limit == "upper" else "below the lower"
            where = (f"{r.time_label.split(' ')[0]} {r.worst_time:g}: angle {r.worst_angle:.3f} rad, velocity "
                     f"{r.worst_velocity:.3f} rad/s, {side} limit")
        lines.append(f"{r.joint:<16} {r.frames:>8} {r.outside_data:>13.2%} {hard:>13} "
                     f"{r.worst_excess_nm:>17.2f}  {where}")
    return "\n".join(lines)
