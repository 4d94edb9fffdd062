"""Predict where the optimal belief path lies with the packaged U-Net, then compare with RI-RRT*.

Loads the default model (``UNet_Weights.DEFAULT``, or its ONNX Runtime export with ``--onnx``),
predicts the 64x64 path density of the embedded default problem in one call, plans the same
problem with RI-RRT* and writes the prediction-vs-label figure. Run:

    python examples/predict_density.py [--out density.png] [--nodes 6000] [--onnx]
"""

import argparse
import time

import ompl_belief as obl  # import before any ompl module (fixes the 1.7.0 wheel's exit crash)
from ompl_belief._ompl import ou
from ompl_belief.learning import load_default_model, plot_predictions, predict_problem

ou.setLogLevel(ou.LOG_WARN)  # no per-solve Info lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="density.png", help="figure to write (default density.png)")
    ap.add_argument("--nodes", type=int, default=6000, help="RI-RRT* node budget (default 6000)")
    ap.add_argument("--onnx", action="store_true", help="run the model with ONNX Runtime")
    args = ap.parse_args()

    problem = obl.default_problem()
    model = load_default_model(backend="onnx" if args.onnx else "torch")
    predict_problem(model, problem)  # warm-up (first call allocates)
    t = time.perf_counter()
    density = predict_problem(model, problem)  # (64, 64): density[i, j] at (x_i, y_j)
    ms = 1e3 * (time.perf_counter() - t)
    print(f"density {density.shape[0]}x{density.shape[1]} in {ms:.1f} ms "
          f"({'ONNX Runtime' if args.onnx else 'PyTorch'}); "
          f"{int((density > 0.5).sum())} pixels above 0.5")

    result = obl.plan(problem, "ri-rrtstar", time_limit=60, seed=1, max_nodes=args.nodes)
    if not result.solved:
        raise SystemExit("RI-RRT* found no path; raise --nodes")
    print(f"RI-RRT*: cost {result.cost:.4f} in {result.time:.2f} s ({result.num_nodes} nodes)")
    path = plot_predictions(model, [(problem, result.means, result.covs)], args.out)
    print(f"figure written to {path}")


if __name__ == "__main__":
    main()
