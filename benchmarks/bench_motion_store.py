"""Reading clips from BVH text against reading them from the motion store.

Writes the demo corpus (or reads ``--corpus``, a folder of CMU-style BVH) into a temporary
motion store with the ingest stage's code and prints a table: µs per frame to parse and check
the text (what every stage did before the store), to write the store, and to read a clip back
from the store; plus the sizes of the text and of the store.

    python benchmarks/bench_motion_store.py [--corpus FOLDER] [--seconds 6]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from torquelimits.demo.corpus import write_demo_corpus
from torquelimits.ingest.corpus import build_manifest, read_clip
from torquelimits.ingest.listing import list_corpus
from torquelimits.ingest.motion_store import MotionStore


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--corpus", type=Path, help="folder of CMU-style BVH clips (default: the demo corpus)")
    parser.add_argument("--seconds", type=float, default=6.0, help="length of each demo clip")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.corpus or Path(tmp) / "corpus"
        if args.corpus is None:
            write_demo_corpus(folder, seed=7, duration_s=args.seconds)
        corpus = {"name": "bench", "path": str(folder), "format": "bvh", "length_unit": 0.056444, "shards": 1}
        clips = [c for c in list_corpus(corpus) if not c.duplicate_of]

        start = time.perf_counter()
        frames = sum(read_clip(folder / c.relpath, corpus).n_frames for c in clips)
        text_s = time.perf_counter() - start

        start = time.perf_counter()
        manifest, _ = build_manifest(corpus, Path(tmp) / "motions")  # hashes, parses, checks, writes
        ingest_s = time.perf_counter() - start

        store = MotionStore(Path(tmp) / "motions" / "shard0.arrow")
        start = time.perf_counter()
        read_frames = sum(store.read(c, sha256=h).n_frames for c, h in zip(manifest["clip_id"], manifest["sha256"]))
        store_s = time.perf_counter() - start
        text_bytes = sum(c.size for c in clips)
        store_bytes = (Path(tmp) / "motions" / "shard0.arrow").stat().st_size

    print(f"{len(clips)} clips, {frames} frames")
    print(f"{'step':<36}{'µs/frame':>10}")
    print(f"{'parse + check BVH text':<36}{text_s / frames * 1e6:>10.2f}")
    print(f"{'ingest (hash, parse, check, store)':<36}{ingest_s / frames * 1e6:>10.2f}")
    print(f"{'read a clip from the store':<36}{store_s / read_frames * 1e6:>10.2f}")
    print(f"text {text_bytes / 2**20:.1f} MiB, store {store_bytes / 2**20:.1f} MiB")


if __name__ == "__main__":
    main()
