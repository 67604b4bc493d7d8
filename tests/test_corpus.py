"""Corpus listing: manifest, shards, rejected clips, strict mode."""

from __future__ import annotations

import numpy as np
import pytest

from torquelimits.ingest.bvh import write_bvh
from torquelimits.core.tables import MANIFEST, REJECTED_CLIPS, conform
from torquelimits.ingest.corpus import assign_shards, build_manifest, file_sha256
from torquelimits.core.motion import Motion, MotionError

from families import canonical_test_motion
from test_bvh import small_motion


@pytest.fixture
def corpus(tmp_path):
    """Full-body clips on the canonical skeleton (100 Hz), a truncated one and a 2-frame one."""
    root = tmp_path / "corpus"
    (root / "sub").mkdir(parents=True)
    for k, n in enumerate([40, 60, 25]):
        write_bvh(canonical_test_motion(n_frames=n, frame_rate=100.0), root / ("sub" if k == 2 else ".")
                  / f"{k + 7:02d}_{k:02d}.bvh")
    good = (root / "07_00.bvh").read_text().splitlines()
    (root / "08_bad_truncated.bvh").write_text("\n".join(good[:-4]))
    m = canonical_test_motion(n_frames=2, frame_rate=100.0)
    write_bvh(m, root / "09_short.bvh")
    return {"name": "tiny", "path": str(root), "format": "bvh", "length_unit": 1.0, "up_axis": "y",
            "drop_first_frame": False, "frame_rate": None, "shards": 2}


def test_manifest_lists_good_clips_and_rejects_bad_ones(corpus):
    manifest, rejected = build_manifest(corpus, n_shards=2)
    assert list(manifest["clip_id"]) == ["07_00", "08_01", "sub/09_02"]
    assert list(manifest["frames"]) == [40, 60, 25]
    assert list(manifest["subject"]) == ["07", "08", "09"]
    np.testing.assert_allclose(manifest["duration"], [0.4, 0.6, 0.25])
    assert manifest["sha256"][0] == file_sha256(manifest["path"][0])
    reasons = dict(zip(rejected["clip_id"], rejected["reason"]))
    assert set(reasons) == {"08_bad_truncated", "09_short"}
    assert "08_bad_truncated.bvh: truncated" in reasons["08_bad_truncated"]
    assert "09_short.bvh: clip has 2 frames" in reasons["09_short"]
    # Longest clip alone on shard 0, the other two together on shard 1.
    assert list(manifest["shard"]) == [1, 0, 1]
    # The writer's tables are those of the schemas (conform raises otherwise).
    conform(manifest, MANIFEST, "manifest")
    conform(rejected, REJECTED_CLIPS, "rejected")


def test_strict_mode_fails_on_first_bad_clip(corpus):
    with pytest.raises(MotionError, match="08_bad_truncated.bvh: truncated"):
        build_manifest(corpus, n_shards=2, strict=True)


def test_a_skeleton_of_no_known_family_is_rejected_with_the_families_named(corpus):
    """Decision: no generic fallback. A 5-joint skeleton (no hips, no arms) cannot carry a
    body; it is rejected, naming the file, the family search and the ``joint_map`` way out."""
    path = f"{corpus['path']}/10_tiny.bvh"
    write_bvh(small_motion(n_frames=30), path)
    manifest, rejected = build_manifest(corpus, n_shards=2)
    assert "10_tiny" not in set(manifest["clip_id"])
    reason = dict(zip(rejected["clip_id"], rejected["reason"]))["10_tiny"]
    assert "10_tiny.bvh: skeleton family not recognised" in reason
    assert "cmu_cgspeed" in reason and "joint_map" in reason


def test_manifest_is_deterministic(corpus):
    a, _ = build_manifest(corpus, n_shards=3)
    b, _ = build_manifest(corpus, n_shards=3)
    assert a.equals(b)


def test_shards_balance_frames():
    frames = np.array([100, 90, 50, 40, 30, 10])
    shard = assign_shards(frames, 2)
    loads = np.bincount(shard, weights=frames)
    # Longest-processing-time-first is within 4/3 of the best makespan (Graham 1969).
    assert loads.max() <= 4 / 3 * frames.sum() / 2 and set(shard) == {0, 1}
