"""The numbers of the README model card for a weights file, measured in one run (not a test).

For ``WEIGHTS`` (default: the packaged ``UNet_Weights.DEFAULT``) on the packaged dataset:

* test metrics per family (BCE, IoU, Dice, pooled IoU/Dice, waypoint and path coverage) at
  threshold 0.5, and a threshold sweep of IoU and waypoint coverage (what a sampler cut-off
  would keep);
* size (parameters, file bytes) and training recipe (epochs, best epoch, examples, wall time);
* latency of one 64x64 problem (encode + forward, median) for eager PyTorch with 1 thread and,
  when ``onnxruntime`` is installed, the packaged ONNX export, plus their ratio.

Usage::

    python benchmarks/model_card.py [--weights RUN/best.pt] [--onnx FILE.onnx] [--json]
"""

from __future__ import annotations

import argparse
import json
import os

import ompl_belief  # noqa: F401  (OMPL import fix first)
from ompl_belief.dataset import PACKAGED_DATASET_DIR, load_examples
from ompl_belief.learning import evaluate, load_weights, predict_problem
from ompl_belief.learning.weights import UNet_Weights

from _timing import median_seconds  # noqa: E402  (sibling script module)

THRESHOLDS = (0.1, 0.2, 0.3, 0.5, 0.7)
KEYS = ("bce", "iou", "dice", "iou_pooled", "dice_pooled", "waypoint_coverage", "path_coverage",
        "full_path_coverage")


def _latency_ms(model, problem, repeats: int) -> float:
    return 1e3 * median_seconds(lambda: predict_problem(model, problem, threads=1), repeats, 5)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default=UNet_Weights.DEFAULT.value.path)
    ap.add_argument("--onnx", default=UNet_Weights.DEFAULT.value.onnx_path,
                    help="ONNX export to time (default: the packaged one, if present)")
    ap.add_argument("--data", default=PACKAGED_DATASET_DIR)
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    model, meta = load_weights(args.weights)
    card = {"weights": os.path.abspath(args.weights), "bytes": os.path.getsize(args.weights),
            "num_params": meta["num_params"], "config": meta["config"], "grid": meta["grid"],
            "recipe": meta["recipe"], "val_metrics": meta["metrics"], "test": {}, "sweep": {}}
    for family in ("literature", "circle"):
        res = evaluate(model, args.data, "test", family)
        card["test"][family] = {k: res[k] for k in ("n",) + KEYS if k in res}
        card["sweep"][family] = {
            str(t): {k: r[k] for k in ("iou", "waypoint_coverage", "path_coverage")}
            for t in THRESHOLDS
            for r in [evaluate(model, args.data, "test", family, threshold=t)]
        }
    problem = load_examples(args.data, "test", "literature")[0].problem
    card["latency_ms"] = {"torch_1_thread": _latency_ms(model, problem, args.repeats)}
    if args.onnx and os.path.isfile(args.onnx):
        try:
            from ompl_belief.learning.export import OnnxUNet

            runner = OnnxUNet(args.onnx, threads=1)
        except ImportError as exc:
            print(f"ONNX Runtime row skipped: {exc}")
        else:
            card["latency_ms"]["onnx_1_thread"] = _latency_ms(runner, problem, args.repeats)
            card["onnx_bytes"] = os.path.getsize(args.onnx)
    card["loadavg_1min"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(card, indent=1, sort_keys=True))
        return
    r = card["recipe"]
    print(f"weights {card['weights']} ({card['bytes'] / 1e6:.2f} MB, {card['num_params']:,} "
          f"params, grid {card['grid'][0]}x{card['grid'][1]}); trained {r.get('epochs_run')} "
          f"epochs, best {r.get('best_epoch')}, {r.get('train_examples')} train / "
          f"{r.get('val_examples')} val examples")
    print("| test set | n | BCE | IoU | Dice | waypoint coverage | path coverage |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for family, m in card["test"].items():
        print(f"| {family} | {m['n']} | {m['bce']:.4f} | {m['iou']:.3f} | {m['dice']:.3f} | "
              f"{m['waypoint_coverage']:.3f} | {m['path_coverage']:.3f} |")
    print("\nthreshold sweep (IoU / waypoint coverage):")
    for family, rows in card["sweep"].items():
        cells = ", ".join(f"{t}: {v['iou']:.3f} / {v['waypoint_coverage']:.3f}"
                          for t, v in rows.items())
        print(f"  {family}: {cells}")
    lat = card["latency_ms"]
    line = f"\nlatency one 64x64 problem (encode + forward, median): PyTorch {lat['torch_1_thread']:.2f} ms"
    if "onnx_1_thread" in lat:
        line += (f", ONNX Runtime {lat['onnx_1_thread']:.2f} ms "
                 f"({lat['torch_1_thread'] / lat['onnx_1_thread']:.2f}x)")
    print(line + f"; load avg {card['loadavg_1min']:.2f}")


if __name__ == "__main__":
    main()
