"""The shared real clips of other skeleton families through the pipeline's stages.

CMU 02_03 retargeted onto a Reallusion CC rig (``../shared/mocap/cmu-cc-rig``: 101 joints,
cm, Z-up skeleton under a root turned -90° about X, so the motion is Y up) and CMU 13_39 in
ASF/AMC (``../shared/mocap/cmu-asf``), each as a corpus folder: ingest into the motion store
(family detection, canonical retargeting, ``up_axis: auto``), the Anny body of the subject,
the dynamics stage and the limits stage's joint coordinates.

Physics checked: the jump starts and ends standing, so its mean vertical ground force over
the clip is body weight (momentum balance), within 10 %. The CC clip is edited data whose
root never moves vertically (constant pelvis height at 2.9 m/s), which no momentum balance
can match; for it only the stages and its kinematics are checked (README, "Supported
skeleton families", gives its figures).
"""

from __future__ import annotations

import numpy as np
import pytest

from torquelimits.body.subjects import build_subject_models
from torquelimits.core.motion import MotionError, standing_height
from torquelimits.dynamics.shard import DynamicsSettings, process_shard
from torquelimits.ingest.corpus import build_manifest, read_clip
from torquelimits.ingest.motion_store import MotionStore
from torquelimits.limits.coordinates import joint_coordinate_table

CORPORA = {
    "cc": dict(name="cc", folder="cmu-cc-rig", format="bvh", length_unit=0.01, up_axis="auto",
               drop_first_frame=False, shards=1),
    "asf": dict(name="asf", folder="cmu-asf", format="asf", up_axis="auto", shards=1),
}


def run_stages(shared_dir, tmp_path, key):
    entry = dict(CORPORA[key])
    folder = shared_dir / "mocap" / entry.pop("folder")
    if not folder.is_dir():
        pytest.skip(f"{folder} not found")
    corpus = dict(entry, path=str(folder))
    manifest, rejected = build_manifest(corpus, tmp_path / "motions", strict=True)
    assert len(manifest) == 1 and rejected.empty
    store = MotionStore(tmp_path / "motions" / "shard0.arrow")
    (body,), _ = build_subject_models(manifest, corpus, {"density": 985.0, "cache_dir": str(tmp_path / "cache")},
                                      {0: store})
    samples_path = tmp_path / "samples.parquet"
    summaries, rejected = process_shard(manifest, corpus, {body.subject: body},
                                        DynamicsSettings.from_config({}, threads=2), str(samples_path), store,
                                        strict=True)
    import pandas as pd

    samples = pd.read_parquet(samples_path)
    motion = store.read(manifest["clip_id"].iloc[0])
    return corpus, motion, body, summaries, samples


@pytest.mark.slow
def test_cc_rig_run_goes_through_every_stage(shared_dir, tmp_path):
    corpus, motion, body, summaries, samples = run_stages(shared_dir, tmp_path, "cc")
    assert motion.meta["family"] == "reallusion_cc" and motion.frame_rate == 60.0 and motion.n_frames == 86
    assert 1.5 < standing_height(motion) < 2.0
    # The run moves 2.9 m/s forward (README of the clip), along the horizontal.
    speed = np.linalg.norm(motion.root_position[-1] - motion.root_position[0]) / (motion.n_frames / 60.0)
    assert 2.5 < speed < 3.3 and np.ptp(motion.root_position[:, 2]) < 0.05
    assert len(summaries) == 1 and set(samples["joint"]) >= {"knee_left", "hip_right", "ankle_left"}
    coords, _, _ = joint_coordinate_table(samples, qp_status_used=["ok", "no_contact", "infeasible"])
    knee = coords[(coords["model_joint"] == "knee") & (coords["side"] == "left")]["angle"]
    # Running: the swing knee flexes past 80° and the stance knee never hyperextends much.
    assert np.degrees(knee.max()) > 80 and np.degrees(knee.min()) > -10


@pytest.mark.slow
def test_asf_amc_jump_ground_force_balances_body_weight(shared_dir, tmp_path):
    corpus, motion, body, summaries, samples = run_stages(shared_dir, tmp_path, "asf")
    assert motion.meta["family"] == "cmu_asf" and motion.n_frames == 351
    first = samples[samples["joint"] == samples["joint"].iloc[0]]
    vertical = first["grf_z"].to_numpy()
    assert abs(vertical.mean() / (body.total_mass * 9.81) - 1.0) < 0.10
    coords, _, _ = joint_coordinate_table(samples)
    assert {"knee", "hip", "ankle", "elbow", "shoulder"} <= set(coords["model_joint"])


def test_a_wrong_up_axis_says_which_one_to_set(shared_dir):
    clip = shared_dir / "mocap" / "cmu-cc-rig" / "02_03.bvh"
    if not clip.is_file():
        pytest.skip(f"{clip} not found")
    corpus = dict(format="bvh", length_unit=0.01, drop_first_frame=False)
    with pytest.raises(MotionError, match=r"02_03.bvh: the body stands along the file's y axis, but the corpus "
                                          r"says up_axis 'z'; set the corpus up_axis to 'y' \(or 'auto'\)"):
        read_clip(clip, dict(corpus, up_axis="z"))
    assert read_clip(clip, dict(corpus, up_axis="y")).meta["family"] == "reallusion_cc"
