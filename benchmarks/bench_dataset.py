"""Benchmark dataset generation and loading (not a test).

Measures, on a small run labelled by the real RI-RRT* (``planning.plan``):

* labelling throughput: examples/s with 1 serial worker and with ``--workers`` processes
  (reported per worker), plus the mean planner time per scene;
* storage: bytes per example of the sharded format (and the projection for 20,000 examples);
* loading: rendered (input, label) pairs per second at 64x64, and encode + label time.

Usage::

    python benchmarks/bench_dataset.py --scenes 16 --workers 2 --node-budget 300
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time

import numpy as np

import ompl_belief  # noqa: F401  (OMPL import fix first)
from ompl_belief.dataset import generate, load_records, render_record, stats
from ompl_belief.learning import encode_problem, label_tube
from ompl_belief.dataset.format import npz_bytes, pack_examples, problem_from_record


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--node-budget", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="keep the datasets here (default: a temp dir)")
    ap.add_argument("--labeller", default="ompl_belief.planning:plan")
    args = ap.parse_args()

    base = args.out or tempfile.mkdtemp(prefix="bench-dataset-")
    report = {"scenes": args.scenes, "node_budget": args.node_budget, "workers": args.workers}
    common = dict(node_budget=args.node_budget, time_limit=600.0, progress=False,
                  shard_size=max(1, args.scenes // 4), labeller=args.labeller)

    t = time.perf_counter()
    s1 = generate(os.path.join(base, "serial"), args.scenes, args.seed, executor="serial", **common)
    dt1 = time.perf_counter() - t
    report["serial"] = {"wall_s": dt1, "examples": s1["examples"], "failures": s1["failures"],
                        "examples_per_s": s1["examples"] / dt1,
                        "plan_time_mean_s": s1["plan_time_s"]["mean"] if s1["plan_time_s"] else None}
    t = time.perf_counter()
    s2 = generate(os.path.join(base, "procs"), args.scenes, args.seed, executor="process",
                  workers=args.workers, **common)
    dt2 = time.perf_counter() - t
    report["process"] = {"wall_s": dt2, "examples": s2["examples"],
                         "examples_per_s": s2["examples"] / dt2,
                         "examples_per_s_per_worker": s2["examples"] / dt2 / args.workers,
                         "note": "includes worker start-up (spawn + imports)"}

    st = stats(os.path.join(base, "serial"))
    with open(os.path.join(base, "serial", "manifest.json")) as fh:
        n_shards = len(json.load(fh)["subsets"]["train/literature"]["shards"])
    empty = len(npz_bytes(pack_examples({"format": "x"}, [], [])))  # fixed bytes per shard
    marginal = (st["bytes"] - n_shards * empty) / max(st["examples"], 1)
    report["storage"] = {
        "bytes_total": st["bytes"], "shards": n_shards,
        "bytes_per_example_this_run": st["bytes_per_example"],
        "fixed_bytes_per_shard": empty,
        "marginal_bytes_per_example": marginal,
        "bytes_per_example_at_256_per_shard": marginal + empty / 256,
        "projected_MB_for_20000": (20000 * marginal + math.ceil(20000 / 256) * empty) / 1e6,
        "waypoints_mean": st["subsets"]["train/literature"]["summary"]["waypoints"]["mean"],
    }

    recs = load_records(os.path.join(base, "serial"))
    t = time.perf_counter()
    reps = 0
    while time.perf_counter() - t < 2.0:
        for r in recs:
            render_record(r, (64, 64))
            reps += 1
    report["render_pairs_per_s_64"] = reps / (time.perf_counter() - t)
    probs = [problem_from_record(r["scene"]) for r in recs]
    enc, lab = [], []
    for r, p in zip(recs, probs):
        for _ in range(20):
            a = time.perf_counter()
            encode_problem(p, (64, 64))
            b = time.perf_counter()
            label_tube(r["means"], r["covs"], p.chi2, p.W, (64, 64))
            c = time.perf_counter()
            enc.append(b - a)
            lab.append(c - b)
    report["encode_ms_median"] = 1e3 * float(np.median(enc))
    report["label_ms_median"] = 1e3 * float(np.median(lab))
    report["dir"] = base
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
