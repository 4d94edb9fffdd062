"""RI-RRT* with the learned sampler vs the uniform sampler on packaged test scenes (not a test).

For ``--scenes`` scenes of the packaged dataset's test split (``--family``), runs RI-RRT* to
``--max-nodes`` twice in the same process, once with the uniform belief sampler and once with
:func:`~ompl_belief.learning.use_learned_sampler` (packaged model), same seeds, and reads each
run's anytime cost history. Reference cost: the scene's stored label (RI-RRT*, 6,000 nodes,
converged to ~1 %, see the data card). Prints, per node budget, the median cost excess over
the reference for both samplers, and the median wall time until a run is within ``--within``
of the reference (with the ratio uniform / learned). The learned run's time includes the
network and mixture fit. Every final path is checked with the independent verifier.

    python benchmarks/bench_learned_sampler.py [--scenes 20] [--max-nodes 4000] [--within 0.05]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import ompl_belief  # noqa: F401  (OMPL import fix first)
from ompl_belief._ompl import ou
from ompl_belief.dataset import PACKAGED_DATASET_DIR, load_examples
from ompl_belief.learning import load_default_model, load_weights, use_learned_sampler
from ompl_belief.planning import make_simple_setup
from ompl_belief.verify import verify_path

from convergence import cost_at  # noqa: E402  (sibling script: best cost within a node budget)

BUDGETS = (250, 500, 1000, 2000, 4000)


def _run(problem, seed: int, max_nodes: int, model=None, uniform_fraction: float = 0.2):
    t0 = time.perf_counter()
    setup = make_simple_setup(problem, "ri-rrtstar", seed=seed)
    setup.planner.max_nodes = max_nodes
    if model is not None:
        use_learned_sampler(setup, model, uniform_fraction=uniform_fraction)
    offset = time.perf_counter() - t0  # network + mixture fit (0 for uniform)
    setup.solve(600.0)
    res = setup.result(time.perf_counter() - t0)
    ok = res.solved and verify_path(problem, res.means, res.covs).ok
    # the planner's history rows: (seconds of solving, nodes added, cost)
    hist = [(offset + t, n, c) for t, n, c in setup.planner.cost_history]
    return hist, ok


def _time_within(hist, target):
    for t, _, c in hist:
        if c <= target:
            return t
    return math.inf


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--family", default="literature", choices=("literature", "circle"))
    ap.add_argument("--max-nodes", type=int, default=4000)
    ap.add_argument("--within", type=float, default=0.05)
    ap.add_argument("--uniform-fraction", type=float, default=0.2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--weights", default="DEFAULT", help="weights file (default: packaged model)")
    args = ap.parse_args()
    ou.setLogLevel(ou.LOG_WARN)

    model = load_default_model() if args.weights == "DEFAULT" else load_weights(args.weights)[0]
    examples = load_examples(PACKAGED_DATASET_DIR, "test", args.family)[: args.scenes]
    budgets = [b for b in BUDGETS if b <= args.max_nodes]
    excess = {"uniform": [], "learned": []}
    t_within = {"uniform": [], "learned": []}
    failures = {"uniform": 0, "learned": 0}
    for k, ex in enumerate(examples):
        ref = ex.cost
        for name, m in (("uniform", None), ("learned", model)):
            hist, ok = _run(ex.problem, args.seed + k, args.max_nodes, m, args.uniform_fraction)
            failures[name] += not ok
            excess[name].append([cost_at(hist, b) / ref - 1.0 for b in budgets])
            t_within[name].append(_time_within(hist, ref * (1.0 + args.within)))
        print(f"scene {ex.index}: ref {ref:.4f}; excess at {budgets[-1]} nodes uniform "
              f"{excess['uniform'][-1][-1]:+.3f} learned {excess['learned'][-1][-1]:+.3f}; "
              f"time to within {100 * args.within:g} %: uniform {t_within['uniform'][-1]:.2f} s, "
              f"learned {t_within['learned'][-1]:.2f} s", flush=True)

    print(f"\n{len(examples)} test/{args.family} scenes, RI-RRT* seeds {args.seed}.., "
          f"uniform fraction {args.uniform_fraction}; verifier failures: {failures}")
    print(" nodes  median excess uniform  learned   solved uniform  learned")
    for i, b in enumerate(budgets):
        cu = np.array([e[i] for e in excess["uniform"]])
        cl = np.array([e[i] for e in excess["learned"]])
        print(f"{b:6d}  {np.median(cu):20.4f}  {np.median(cl):7.4f}   "
              f"{np.isfinite(cu).mean():14.2f}  {np.isfinite(cl).mean():7.2f}")
    tu, tl = np.array(t_within["uniform"]), np.array(t_within["learned"])
    mu, ml = np.median(tu), np.median(tl)  # inf when fewer than half of the runs get there
    ratio = f"{mu / ml:.2f}x" if np.isfinite(mu) and np.isfinite(ml) else "n/a (a median is inf)"
    print(f"median time to within {100 * args.within:g} % of the label cost: uniform "
          f"{mu:.2f} s ({np.isfinite(tu).mean():.0%} reach it within {args.max_nodes} nodes), "
          f"learned {ml:.2f} s ({np.isfinite(tl).mean():.0%}); ratio uniform/learned {ratio}")


if __name__ == "__main__":
    main()
