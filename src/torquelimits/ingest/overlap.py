"""Corpora that overlap: one folder under two names, a folder inside another, a clip in two corpora.

Every corpus is listed, ingested and counted on its own, so a clip that two corpora hold would
enter the limits twice (its frames, its subject). Within one corpus a copy is counted once
(:func:`torquelimits.ingest.listing.list_corpus`, ``duplicate_of``); across corpora the
workflow refuses to start instead: the corpora's settings (length unit, up axis, subjects table)
may read the same bytes differently, and only the user can say which reading is meant
(docs/decisions.md, "Corpora that overlap").
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from torquelimits.ingest.listing import ClipFile

#: Shared clips named in a refusal; the rest are counted.
SHOWN_CLIPS = 3


def path_overlap_problems(corpora: Sequence[Mapping[str, Any]]) -> list[str]:
    """Pairs of corpora whose folders, resolved (links, ``..``, a trailing slash), are one folder
    or one inside the other; each problem names both corpora and the folders."""
    resolved = [(i, c["name"], Path(c["path"]).resolve()) for i, c in enumerate(corpora)]
    problems = []
    for a, (i, name_i, path_i) in enumerate(resolved):
        for j, name_j, path_j in resolved[a + 1:]:
            first, second = f"corpora[{i}] ({name_i})", f"corpora[{j}] ({name_j})"
            if path_i == path_j:
                problems.append(f"{first} and {second}: the same folder {path_i}; each clip would be "
                                "counted twice: list the folder once")
            elif path_i in path_j.parents or path_j in path_i.parents:
                outer, inner = (first, second) if path_i in path_j.parents else (second, first)
                inner_path, outer_path = (path_j, path_i) if path_i in path_j.parents else (path_i, path_j)
                problems.append(f"{inner}: folder {inner_path} is inside the folder {outer_path} of {outer}; "
                                "its clips would be counted twice: list only one of them")
    return problems


def shared_clip_problems(listings: Mapping[str, tuple[Mapping[str, Any], Sequence[ClipFile]]]) -> list[str]:
    """Pairs of corpora that hold a clip with the same bytes (same SHA-256), one problem per pair.

    Parameters
    ----------
    listings : corpus name -> (corpus config entry, its clips as listed), in config order

    Returns
    -------
    list of str, each naming both corpora, the count and the first :data:`SHOWN_CLIPS` pairs
    of files. Empty files and files that could not be read are not compared.
    """
    holders: dict[str, dict[str, str]] = defaultdict(dict)  # sha256 -> corpus -> its first file
    for name, (_, clips) in listings.items():
        for clip in clips:
            if clip.sha256 and clip.size > 0:
                holders[clip.sha256].setdefault(name, clip.relpath)
    pairs: dict[tuple[str, str], list[tuple[Path, Path]]] = defaultdict(list)
    order = list(listings)
    for firsts in holders.values():
        if len(firsts) < 2:
            continue
        names = sorted(firsts, key=order.index)
        for a, first in enumerate(names):
            for second in names[a + 1:]:
                pairs[(first, second)].append((Path(listings[first][0]["path"]) / firsts[first],
                                               Path(listings[second][0]["path"]) / firsts[second]))
    problems = []
    for (first, second), shared in sorted(pairs.items(), key=lambda item: (order.index(item[0][0]),
                                                                          order.index(item[0][1]))):
        shared.sort()
        shown = "; ".join(f"{a} = {b}" for a, b in shared[:SHOWN_CLIPS])
        more = f"; and {len(shared) - SHOWN_CLIPS} more" if len(shared) > SHOWN_CLIPS else ""
        problems.append(f"corpora {first} and {second} share {len(shared)} clip(s) by content ({shown}{more}); "
                        f"a clip in two corpora would be counted twice: remove it from one of them")
    return problems
