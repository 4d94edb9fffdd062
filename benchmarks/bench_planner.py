"""RI-RRT* vs OMPL's RRT* on literature scenes, same problem, same process.

For each scene: RI-RRT* with a node budget (default 4,000 nodes) records wall time, first
solution time and final cost; OMPL's RRT* then gets the same wall time on the same problem
(same space, objective, validity checking). Prints per-scene rows, medians and ratios. Every
returned path is checked by the independent verifier.

    python benchmarks/bench_planner.py --scenes 10 --nodes 4000
"""

from __future__ import annotations

import argparse
import statistics
import time

from ompl_belief.planning import plan
from ompl_belief.scenes import literature_scene
from ompl_belief.verify import verify_path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenes", type=int, default=10)
    ap.add_argument("--nodes", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=1, help="first scene seed")
    ap.add_argument("--no-rrtstar", action="store_true", help="skip the OMPL RRT* baseline")
    args = ap.parse_args()

    rows = []
    print(f"{'scene':>5} {'ri time':>8} {'first':>7} {'ri cost':>9} {'rrt* cost':>9} ok")
    for k in range(args.seed, args.seed + args.scenes):
        problem = literature_scene(k)
        t0 = time.perf_counter()
        ri = plan(problem, "ri-rrtstar", time_limit=120.0, seed=k, max_nodes=args.nodes)
        wall = time.perf_counter() - t0
        ok = (not ri.solved) or verify_path(problem, ri.means, ri.covs).ok
        base_cost = float("nan")
        if not args.no_rrtstar:
            base = plan(problem, "rrtstar", time_limit=max(wall, 0.1), seed=k)
            base_cost = base.cost
            ok = ok and ((not base.solved) or verify_path(problem, base.means, base.covs).ok)
        first = ri.first_solution_time if ri.first_solution_time is not None else float("nan")
        rows.append((wall, first, ri.cost, base_cost, ri.solved))
        print(f"{k:5d} {wall:8.3f} {first:7.3f} {ri.cost:9.4f} {base_cost:9.4f} "
              f"{'yes' if ok else 'VERIFY FAILED'}")

    solved = [r for r in rows if r[4]]
    print(f"\nRI-RRT* solved {len(solved)}/{len(rows)} scenes with {args.nodes} nodes")
    print(f"median wall time      {statistics.median(r[0] for r in rows):.3f} s")
    if solved:
        print(f"median first solution {statistics.median(r[1] for r in solved):.3f} s")
        print(f"median final cost     {statistics.median(r[2] for r in solved):.4f}")
    if not args.no_rrtstar:
        both = [r for r in solved if r[3] == r[3] and r[3] != float("inf")]
        print(f"OMPL RRT* (same time) solved {len(both)}/{len(rows)}")
        if both:
            ratio = statistics.median(r[3] / r[2] for r in both)
            print(f"median cost ratio RRT*/RI-RRT* on scenes both solved: {ratio:.3f}")


if __name__ == "__main__":
    main()
