"""Validation table of the dynamics stage over every real clip in ``../shared/mocap/`` (prints only).

Per clip: frames, share ``infeasible``, mean vertical ground force / body weight (over the clip, and
over the frames with contact: "where the feet carry the body", issue 9), share of frames with contact, root residual
force (% BW) and moment (N·m), median and 95th percentile over frames with contact, share of
contact frames whose balancing centre of pressure lies inside the support polygon, and peak
sagittal hip, knee and ankle torques (N·m/kg, both sides, the segment-frame x component: the
mediolateral axis of the canonical segment frames) in single and double support. On the OpenSim walk also
each foot's vertical force against its plate, contact detection against the plates and the
correlation of the torques with OpenSim's inverse dynamics.

Published peak sagittal moments (N·m/kg, internal moments per body mass):
- running: Schache et al. 2011, "Effect of running speed on lower limb joint kinetics", Med. Sci.
  Sports Exerc. 43(7):1260-1271 (doi:10.1249/MSS.0b013e3182084929), Table 1, 8 runners: at
  3.50 m/s peak hip extension (stance) 2.02, knee extension (midstance) 3.12, ankle
  plantarflexion 2.94; at 5.02 m/s 2.95, 3.52, 3.55. The band printed is 3.50-5.02 m/s. (The
  paper itself was not accessible here: the knee values 3.12 / 3.52 are in two independent
  public transcriptions of Table 1, the hip and ankle values in one of them.) Hamner & Delp 2013
  (J. Biomech. 46:780-787), quoted before, is a muscle-driven simulation study whose joint
  moments could not be read here, so it is no longer cited for them.
- walking at ~1.2-1.4 m/s: ankle 1.4-1.8, knee 0.4-1.0, hip 0.6-1.2, attributed to Winter
  (*Biomechanics and Motor Control of Human Movement*, 4th ed. 2009, ch. 5): NOT verified
  against the book (no accessible copy); indicative only, the OpenSim walk's own inverse
  dynamics (below) is the checked reference for walking.
- jumping: none is printed here. The peaks of drop vertical jumps (Akasaka et al. 2017, the
  phase of each peak not stated) and the one verified landing value (the knee of a 0.44 m drop
  landing, Verniba et al. 2017) are set against the jump and its landing in
  ``corpus_families_figures.py``; the per-support-phase peaks here are not landing peaks.
These are whole-stride peaks, so a per-phase peak may be lower.

Clips the pipeline cannot read are listed with the reason. Run (about a minute; first Anny build per machine ~90 s):

    PYTHONPATH=src python benchmarks/validation_figures.py [--split min_norm] [--sole-error H,B]
        [--clip KIND:UNIT:PATH ...] [key=value ...]

where ``key=value`` overrides a DynamicsSettings field (e.g. ``effort_weight=1e-3``,
``sole_reference=plane``). ``--sole-error H,B`` (m) moves every body's heel points H and ball and
toe points B further out along the sole's normal (positive: the mesh sole sits lower), a
sensitivity run for a mesh sole that sits off the subject's by different amounts at heel and
ball (on a real run the ground landed 3.7 cm below the belt: ``--sole-error 0.037,0``).
``--clip run:0.056444:/data/09_03.bvh`` adds a clip of your own to the table (kind walk, run or
jump for the published band; metres per file unit; the up axis is found, the subject's body is
built from the clip's skeleton).
"""

from __future__ import annotations

import argparse
import re
import dataclasses
import sys
from pathlib import Path

import numpy as np
import pandas as pd

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "mocap"

from torquelimits.body.segments import BodyModel  # noqa: E402
from torquelimits.body.subjects import SubjectInfo, build_subject_model, read_subjects_table  # noqa: E402
from torquelimits.dynamics import validation as V  # noqa: E402
from torquelimits.dynamics.qp import QP_SOLVER_KEYS  # noqa: E402
from torquelimits.dynamics.shard import DynamicsSettings, clip_dynamics  # noqa: E402
from torquelimits.ingest.corpus import read_clip  # noqa: E402

CMU_UNIT = 0.0254 / 0.45
#: (clip label, path below ../shared/mocap, corpus entry, subject info, published kind)
CLIPS = [
    ("cmu/02_01 walk", "cmu/02_01.bvh", {"format": "bvh", "length_unit": CMU_UNIT, "up_axis": "y"},
     SubjectInfo(height=1.75, gender=0.0), "walk"),
    ("cmu/01_01 hops", "cmu/01_01.bvh", {"format": "bvh", "length_unit": CMU_UNIT, "up_axis": "y"},
     SubjectInfo(), "jump"),
    ("cmu-cc-rig/02_03 run", "cmu-cc-rig/02_03.bvh", {"format": "bvh", "length_unit": 0.01, "up_axis": "auto"},
     SubjectInfo(), "run"),
    ("cmu-asf/13_39 jump", "cmu-asf/13_39.amc", {"format": "asf", "up_axis": "auto"}, SubjectInfo(), "jump"),
    ("opensim-walk", "opensim-walk/gait2392s01_walk1.bvh",
     {"format": "bvh", "length_unit": 0.056444, "up_axis": "y", "subjects": "opensim-walk/subjects.csv"},
     None, "walk"),
]
#: Published bands (see the module docstring: run = Schache et al. 2011 Table 1, 3.50-5.02 m/s;
#: walk = unverified Winter 2009 band; jump: see corpus_families_figures.py).
PUBLISHED = {"walk": {"hip": "0.6-1.2", "knee": "0.4-1.0", "ankle": "1.4-1.8"},
             "run": {"hip": "2.0-3.0", "knee": "3.1-3.5", "ankle": "2.9-3.6"},
             "jump": {"hip": "-", "knee": "-", "ankle": "-"}}
JOINTS = {"hip": "hip", "knee": "knee", "ankle": "ankle"}


def displace_sole(body: BodyModel, heel: float, ball: float) -> BodyModel:
    """The body with its foot contact points moved ``heel`` / ``ball`` m out along the sole normal.

    Per ankle segment the sole plane is the least-squares plane of its points (heel, medial and
    lateral heel, medial and lateral ball), its normal oriented away from the joint; heel points
    are those on the heel's side (the segment's first point) of the plane's centroid along its
    long axis, the others and the toe segment's points are ball points.
    """
    contacts = {name: np.array(p, dtype=float) for name, p in body.contact_points.items()}
    for side in ("left", "right"):
        ankle, toe = f"ankle_{side}", f"toe_{side}"
        if ankle not in contacts or len(contacts[ankle]) < 3:
            continue
        points = contacts[ankle]
        centre = points.mean(axis=0)
        _, _, axes = np.linalg.svd(points - centre)
        normal = axes[2] if axes[2] @ centre > 0 else -axes[2]  # away from the joint (origin)
        heel_side = np.sign((points - centre) @ axes[0]) == np.sign((points[0] - centre) @ axes[0])
        contacts[ankle] = points + np.where(heel_side, heel, ball)[:, None] * normal
        if toe in contacts:  # the toe frame differs: move along the same world direction at rest
            contacts[toe] = contacts[toe] + ball * normal
    return dataclasses.replace(body, contact_points=contacts)


def clip_figures(label: str, relative: str, corpus: dict, info: SubjectInfo | None, kind: str,
                 settings: DynamicsSettings, sole_error: tuple[float, float] = (0.0, 0.0)) -> tuple[dict, dict | None]:
    path = SHARED / relative
    corpus = {"name": re.sub(r"[^A-Za-z0-9_-]", "_", label), **corpus}
    stem = path.stem.split("_")[0]
    if info is None:
        info = read_subjects_table(SHARED / corpus.pop("subjects"))[stem]
    body, _ = build_subject_model(stem, str(path), corpus, {"density": 985.0}, info=info)
    if any(sole_error):
        body = displace_sole(body, *sole_error)
    motion = read_clip(str(path), corpus, subject=stem)
    result = clip_dynamics(motion, body, settings)
    names = motion.skeleton.names
    sides = V.foot_sides(names, result.contact_segments)
    phase = V.support_phase(result.active, sides)
    weight = body.total_mass * settings.gravity
    contact = result.active.any(axis=1)
    residual_force = np.linalg.norm(result.root_residual[contact, :3], axis=1) / weight * 100
    residual_moment = np.linalg.norm(result.root_residual[contact, 3:], axis=1)
    cop = V.balancing_cop(result.root_wrench, result.kinematics.root_position, result.ground)
    row = {"clip": label, "frames": motion.n_frames, "infeasible_%": 100 * np.mean(result.status == "infeasible"),
           "grf/bw": V.foot_vertical_forces(result.forces, result.active, sides).sum(axis=1).mean() / weight,
           "grf_contact/bw": V.foot_vertical_forces(result.forces, result.active, sides).sum(axis=1)[contact].mean()
           / weight,
           "contact_%": 100 * contact.mean(),
           "resF_med_%bw": np.nanmedian(residual_force), "resF_p95_%bw": np.nanpercentile(residual_force, 95),
           "resM_med_Nm": np.nanmedian(residual_moment), "resM_p95_Nm": np.nanpercentile(residual_moment, 95),
           "cop_in": np.nanmean(V.cop_inside_support(cop, result.contact_points, result.active))}
    for joint, segment in JOINTS.items():
        for support in ("single", "double"):
            peaks = [V.peak_abs(result.joint_torques[:, names.index(f"{segment}_{side}"), 0], phase == support)
                     for side in ("left", "right")]
            row[f"{joint}_{support[0]}s"] = np.nanmax(peaks) / body.total_mass
    row.update({f"pub_{j}": PUBLISHED[kind][j] for j in JOINTS})
    extra = None
    if label == "opensim-walk":
        reference = pd.read_parquet(path.parent / "reference.parquet")
        extra = V.opensim_comparison(names, result.joint_torques, result.active, result.forces,
                                     result.contact_segments, reference, motion.meta["segment_rotations"])
    return row, extra


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", choices=("min_effort", "min_norm"), default=None)
    parser.add_argument("--sole-error", default="0,0", help="heel,ball displacement of the mesh sole (m)")
    parser.add_argument("--clip", action="append", default=[], metavar="KIND:UNIT:PATH",
                        help="also a clip of your own: walk, run or jump, metres per file unit, a BVH or AMC path "
                             "(up axis found; subject = file stem before '_'; repeatable)")
    parser.add_argument("overrides", nargs="*", help="DynamicsSettings field=value")
    args = parser.parse_args(argv)
    sole_error = tuple(float(v) for v in args.sole_error.split(","))
    fields = {}
    for item in args.overrides:
        key, value = item.split("=", 1)
        fields[key] = value if key in ("solver", "split", "sole_reference") else float(value)
    if args.split:
        fields["split"] = args.split
    settings = DynamicsSettings.from_config({})
    solver_fields = {key: fields.pop(key) for key in list(fields) if key in QP_SOLVER_KEYS}  # eps, solver, ...
    settings = dataclasses.replace(settings, qp_solver=dataclasses.replace(settings.qp_solver, **solver_fields),
                                   **fields)
    if not SHARED.is_dir():
        sys.exit(f"{SHARED} not found: the validation clips live beside the repository")
    clips = list(CLIPS)
    for spec in args.clip:
        kind, unit, path = spec.split(":", 2)
        if kind not in PUBLISHED:
            sys.exit(f"--clip {spec}: KIND must be one of {', '.join(PUBLISHED)}")
        fmt = "asf" if path.lower().endswith(".amc") else "bvh"
        clips.append((f"{Path(path).stem} {kind}", str(Path(path).resolve()),
                      {"format": fmt, "length_unit": float(unit), "up_axis": "auto"}, SubjectInfo(), kind))
    rows, skipped, opensim = [], [], None
    for label, relative, corpus, info, kind in clips:
        try:
            row, extra = clip_figures(label, relative, corpus, info, kind, settings, sole_error)
        except Exception as error:  # one clip the pipeline cannot take must not hide the others
            skipped.append((label, f"{type(error).__name__}: {str(error).splitlines()[0][:150]}"))
            continue
        rows.append(row)
        opensim = extra if extra is not None else opensim
    print(f"settings: split={settings.split} effort_weight={settings.effort_weight} eps={settings.qp_solver.eps} "
          f"cutoff_hz={settings.cutoff_hz} sole_reference={settings.sole_reference} sole_error={sole_error}")
    with pd.option_context("display.width", 250, "display.max_columns", 40, "display.float_format", "{:.2f}".format):
        print(pd.DataFrame(rows).set_index("clip").T.to_string())
    for label, reason in skipped:
        print(f"skipped {label}: {reason}")
    if opensim:
        print("\nOpenSim walk against its force plates and OpenSim inverse dynamics (Delp et al. 2007):")
        for key, value in opensim.items():
            print(f"  {key:32s} {value:8.3f}")


if __name__ == "__main__":
    main()
