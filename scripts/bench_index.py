"""Neighbour index benchmark: recall and cost of the matchers' inverted lists against brute force.

Usage::

    python scripts/bench_index.py DB.npz [--lists 0 240 480] [--probe 10 16] [--frames 3000]
                                  [--json OUT.json]

Fits the default method (``parts``) on the database once per inverted-list count (``--lists``;
``0`` is brute force; default: the method's own choice, about ``sqrt(n)``), then, for each part
(the trunk, each limb) and each ``--probe``, searches the fresh neighbours of realistic frames
(the embedded test takes simulated through the database's layout, seed 4242): the recall of the
exact ``n_fresh`` nearest rows, the rows scored per query, the single-query latency (median,
99th percentile) and the batch throughput. Figures are printed, never asserted.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mocap_core import (ListIndex, NeighbourIndex, create_model, load_database,  # noqa: E402
                        realistic_frames)


def part_queries(model, frames):
    """``[(part model, projected windows (n, d))]`` of each part of a fitted parts ``model``."""
    synthesizer = model.synthesizer()
    out = []
    for part, channels in zip(synthesizer.parts, synthesizer._part_channels):
        chosen = frames if channels is None else frames[:, channels]
        out.append((part.model, part.model.project(part.model.extractor().stream().steps(chosen))))
    return out


def latencies_ms(index, queries, k):
    """Wall time of ``index.query`` on each query, ms ``(n,)``."""
    times = np.empty(len(queries))
    for i, x in enumerate(queries):
        start = time.perf_counter()
        index.query(x, k)
        times[i] = time.perf_counter() - start
    return times * 1000.0


def measure(part, queries, probe):
    """Figures of one part's index with ``probe`` lists read (brute force without lists)."""
    k = part.n_fresh
    exact = NeighbourIndex(part.features_)
    truth, _ = exact.query_many(queries, k)
    if len(part.index_centroids_):
        index = ListIndex(part.features_, part.index_centroids_, part.index_order_,
                          part.index_starts_, probe)
        sizes = np.diff(part.index_starts_)
        scored = sizes[index.nearest_lists(queries)].sum(axis=1)
    else:
        index, scored = exact, np.full(len(queries), len(part.features_))
    start = time.perf_counter()
    found, _ = index.query_many(queries, k)
    batch_s = time.perf_counter() - start
    recall = np.mean([np.isin(t, f).mean() for t, f in zip(truth, found)])
    single = latencies_ms(index, queries, k)
    return {"lists": int(len(part.index_centroids_)), "probe": int(probe) if len(
        part.index_centroids_) else None, "rows": int(len(part.features_)),
        "dims": int(part.features_.shape[1]), "recall": float(recall),
        "scored_median": float(np.median(scored)), "query_median_ms": float(np.median(single)),
        "query_p99_ms": float(np.percentile(single, 99)),
        "batch_queries_per_s": float(len(queries) / batch_s)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("database", type=Path, metavar="DB.npz")
    parser.add_argument("--lists", type=int, nargs="+", default=[None],
                        help="inverted lists per part (0: brute force; default: the method's)")
    parser.add_argument("--probe", type=int, nargs="+", default=[10], help="lists read")
    parser.add_argument("--frames", type=int, default=3000, help="query frames")
    parser.add_argument("--json", type=Path, help="write the figures as JSON")
    args = parser.parse_args(argv)
    database = load_database(args.database)
    rows = []
    for lists in args.lists:
        params = {"index_lists": lists}
        start = time.perf_counter()
        model = create_model("parts", body_params=params, limb_params=params).fit(database)
        fit_s = time.perf_counter() - start
        frames = realistic_frames(_Package(model, database), args.frames)
        for name, (part, queries) in zip(["trunk"] + [f"limb{i}" for i in range(len(
                model.limbs_))], part_queries(model, frames)):
            for probe in args.probe if len(part.index_centroids_) else [None]:
                row = {"part": name, "fit_s": fit_s, **measure(part, queries, probe)}
                rows.append(row)
                print(json.dumps(row), flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")


class _Package:
    """What :func:`realistic_frames` reads of a model package: the layout and the rate."""

    def __init__(self, model, database):
        self.model, self.layout, self.fps = model, database.layout, database.fps


if __name__ == "__main__":
    main()
