"""OMPL Benchmark logs for belief planners on literature scenes (Planner Arena input).

Runs ``ompl.tools.Benchmark`` on each scene for RI-RRT*, OMPL's RRT* and PRM on the same
belief space, objective and validity checking, and writes one ``.log`` per scene. Turn them
into a Planner Arena database with OMPL's ``ompl_benchmark_statistics.py`` (not shipped in the
1.7.0 wheel; OMPL 2.x installs it as ``ompl_benchmark_statistics``, which reads 1.7.0 logs):

    python benchmarks/ompl_benchmark.py --scenes 5 --time 5 --runs 10 --out bench-logs
    ompl_benchmark_statistics bench-logs/*.log -d belief.db   # then load belief.db in plannerarena
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ompl_belief._ompl import og, ot, ou
from ompl_belief.planner import RIRRTstar
from ompl_belief.planning import make_simple_setup
from ompl_belief.scenes import literature_scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1, help="first scene seed")
    ap.add_argument("--time", type=float, default=5.0, help="seconds per run")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", default="bench-logs")
    args = ap.parse_args()
    ou.setLogLevel(ou.LOG_WARN)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for k in range(args.seed, args.seed + args.scenes):
        setup = make_simple_setup(literature_scene(k), planner=None, seed=k)
        bench = ot.Benchmark(setup.ss, f"literature-{k}")
        planners = [RIRRTstar(setup.si), og.RRTstar(setup.si), og.PRM(setup.si)]
        planners[1].setRange(0.15)
        for p in planners:
            bench.addPlanner(p)
        req = ot.Benchmark.Request()
        req.maxTime = args.time
        req.runCount = args.runs
        req.displayProgress = False
        req.saveConsoleOutput = False
        # PRM treats edges as undirected: it is only correct with the symmetric validator, so
        # this benchmark checks every edge in both directions for all planners (conservative).
        setup.motion_validator.symmetric = True
        bench.benchmark(req)
        path = out / f"literature-{k}.log"
        bench.saveResultsToFile(str(path))
        print(f"wrote {path}", flush=True)


if __name__ == "__main__":
    main()
