"""An edit that keeps a clip's size and mtime: missed by the listing's hash cache, found with
``rehash`` (the workflow's ``--config rehash=True``; end to end in tests/test_kill_and_rerun.py)."""

from __future__ import annotations

import hashlib
import os

from torquelimits.core.config import complete_config
from torquelimits.ingest.listing import list_corpus, listing_paths, read_shard_stamp, write_stamps


def test_rehash_finds_an_edit_that_keeps_size_and_mtime(tmp_path):
    root = tmp_path / "corpus"
    root.mkdir()
    clip = root / "01_01.bvh"
    clip.write_text("MOTION 0.125\n")
    corpus = {"name": "c", "path": str(root), "shards": 1}
    results = tmp_path / "results"
    cache = listing_paths(results, corpus)["files"]
    write_stamps(corpus, results)
    info = clip.stat()
    clip.write_text("MOTION 0.126\n")  # one digit
    os.utime(clip, ns=(info.st_atime_ns, info.st_mtime_ns))
    new = hashlib.sha256(clip.read_bytes()).hexdigest()
    assert [c.sha256 for c in list_corpus(corpus, cache=cache)] != [new]  # the cached hash: missed
    assert [c.sha256 for c in list_corpus(corpus, cache=cache, rehash=True)] == [new]
    # The rehashed listing is the cache now, and the stamp follows it.
    write_stamps(corpus, results)
    assert [row["sha256"] for row in read_shard_stamp(listing_paths(results, corpus)["shards"][0])] == [new]


def test_rehash_is_off_by_default_and_not_package_content():
    from torquelimits.package.provenance import CONTENT_SECTIONS

    assert complete_config({})["rehash"] is False
    assert "rehash" not in CONTENT_SECTIONS  # switching it never makes another package
