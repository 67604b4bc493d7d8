"""The start-up listing of a corpus with the hash cache (the default) and with ``rehash: true``.

Lists a corpus as the workflow's start-up does (``torquelimits.ingest.listing.list_corpus`` with
``listing/files.tsv``): once cold (no cache: every clip hashed), then ``--repeats`` times warm with
the cache (stat only) and with ``rehash`` (every clip read and hashed again). The clips are in
the page cache after the first listing, so the rehash figures are SHA-256 speed, not disk speed;
a corpus larger than the free memory, or on a network file system, reads at disk speed.
``--copies N`` builds a synthetic corpus of N copies of every clip of ``--corpus`` (a line
appended per copy, so no copy is a duplicate) in a temporary folder and lists that instead.

    python benchmarks/bench_listing_rehash.py --corpus ../shared/mocap/bandai1 [--copies 20]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from torquelimits.ingest.listing import list_corpus


def synthetic_corpus(source: Path, folder: Path, copies: int) -> None:
    clips = sorted(source.rglob("*.bvh"))
    for k in range(copies):
        sub = folder / f"copy{k:03d}"
        sub.mkdir(parents=True)
        for clip in clips:
            (sub / f"{clip.stem}_{k:03d}.bvh").write_bytes(clip.read_bytes() + f"\n{k}\n".encode())


def timed(corpus: dict, cache: Path, rehash: bool) -> tuple[float, float]:
    wall, cpu = time.perf_counter(), time.process_time()
    list_corpus(corpus, cache=cache, rehash=rehash)
    return time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--corpus", type=Path, required=True, help="folder of BVH clips")
    parser.add_argument("--copies", type=int, default=0, help="list a synthetic corpus of this many copies instead")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.corpus
        if args.copies:
            folder = Path(tmp) / "corpus"
            synthetic_corpus(args.corpus, folder, args.copies)
        corpus = {"name": "bench", "path": str(folder), "format": "bvh", "shards": 8}
        cache = Path(tmp) / "files.tsv"
        files = sorted(folder.rglob("*.bvh"))
        size = sum(os.path.getsize(f) for f in files)
        cold = timed(corpus, cache, rehash=False)
        cached = [timed(corpus, cache, rehash=False) for _ in range(args.repeats)]
        rehashed = [timed(corpus, cache, rehash=True) for _ in range(args.repeats)]
        print(f"corpus {folder}: {len(files)} clips, {size / 2**20:.1f} MiB; {os.cpu_count()} CPUs")
        print(f"{'listing':<22} {'wall s':>8} {'CPU s':>8}")
        print(f"{'cold (no cache)':<22} {cold[0]:>8.3f} {cold[1]:>8.3f}")
        for name, runs in (("cached (default)", cached), ("rehash: true", rehashed)):
            print(f"{name:<22} {statistics.median(r[0] for r in runs):>8.3f} "
                  f"{statistics.median(r[1] for r in runs):>8.3f}   (median of {len(runs)})")


if __name__ == "__main__":
    main()
