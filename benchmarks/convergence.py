"""RI-RRT* cost convergence on literature scenes: justifies the dataset's node budget.

Runs RI-RRT* to ``--max-nodes`` on ``--scenes`` literature scenes, reads each run's anytime
cost history (cost after every improvement, indexed by nodes added) and reports, per node
budget, the solved fraction and the median / 90th-percentile relative excess of the cost at
that budget over the cost at ``--max-nodes``, and the median IoU of the 64x64 label tube of
the path at that budget against the final path's tube (what a dataset label would change).
The tree is grown incrementally (anytime solves with a rising node budget), which gives the
same paths as fresh runs with each budget. Writes a PNG of the curves.

    python benchmarks/convergence.py --scenes 12 --max-nodes 12000 --out convergence.png
"""

from __future__ import annotations

import argparse

import numpy as np

from ompl_belief.scenes import literature_scene


def cost_at(history, budget):
    """Best cost found with at most ``budget`` nodes (``inf`` before the first solution)."""
    best = np.inf
    for _, nodes, cost in history:
        if nodes <= budget:
            best = cost
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenes", type=int, default=12)
    ap.add_argument("--max-nodes", type=int, default=12000)
    ap.add_argument("--seed", type=int, default=1000, help="first scene seed")
    ap.add_argument("--out", default="convergence.png")
    args = ap.parse_args()

    from ompl_belief.planning import make_simple_setup

    budgets = [250, 500, 1000, 1500, 2000, 3000, 4000, 6000, 8000, 12000, 16000]
    budgets = [b for b in budgets if b <= args.max_nodes]
    from ompl_belief.belief import pack
    from ompl_belief.learning.encoding import label_tube

    curves, ious = [], []
    for k in range(args.seed, args.seed + args.scenes):
        problem = literature_scene(k)
        setup = make_simple_setup(problem, "ri-rrtstar", seed=k)
        tubes = []
        for b in budgets:
            setup.planner.max_nodes = b
            setup.solve(600.0)
            means, covs = setup.solution_beliefs()
            tubes.append(label_tube(means, covs, problem.chi2, pack(problem.W)) > 0.5
                         if len(means) else None)
        hist = setup.planner.cost_history
        final = setup.planner.best_cost()
        curve = [cost_at(hist, b) / final - 1.0 if np.isfinite(final) else np.nan for b in budgets]
        iou = [np.nan if t is None or tubes[-1] is None else
               (t & tubes[-1]).sum() / max((t | tubes[-1]).sum(), 1) for t in tubes]
        curves.append(curve)
        ious.append(iou)
        print(f"scene {k}: final cost {final:.4f}; excess at budgets "
              + " ".join(f"{c:.3f}" for c in curve) + "; tube IoU "
              + " ".join(f"{v:.2f}" for v in iou), flush=True)
    I = np.array(ious)
    C = np.array(curves)
    print(f"\n{'nodes':>6} {'solved':>7} {'median excess':>14} {'p90 excess':>11} "
          f"{'median IoU':>11}")
    for j, b in enumerate(budgets):
        col = C[:, j]
        ok = np.isfinite(col)
        med = np.median(col[ok]) if ok.any() else np.nan
        p90 = np.percentile(col[ok], 90) if ok.any() else np.nan
        print(f"{b:6d} {ok.mean():7.2f} {med:14.4f} {p90:11.4f} {np.nanmedian(I[:, j]):11.3f}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for row in C:
        ax.plot(budgets, row, color="0.75", lw=0.8)
    med = [np.median(C[np.isfinite(C[:, j]), j]) if np.isfinite(C[:, j]).any() else np.nan
           for j in range(len(budgets))]
    ax.plot(budgets, med, color="tab:red", lw=2, label="median")
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_xlabel("RI-RRT* nodes")
    ax.set_ylabel(f"cost / cost at {args.max_nodes} nodes - 1")
    ax.set_title(f"RI-RRT* convergence, {args.scenes} literature scenes")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"figure written to {args.out}")


if __name__ == "__main__":
    main()
