"""``ompl-belief train | evaluate | figures | export`` (argparse); torch is imported only when run."""

from __future__ import annotations

import json
import sys

from .._argtypes import grid_shape, nonneg_int, positive_float, positive_int

__all__ = ["add_learning_commands", "add_figure_commands"]


def _cmd_train(args) -> int:
    from ..dataset.format import DatasetError
    from .model import UNetConfig
    from .train import train

    try:
        config = UNetConfig(depth=args.depth, base_channels=args.base_channels,
                            convs_per_block=args.convs_per_block,
                            in_channels=4 if args.alpha_channel else 3)
        summary = train(
            args.data, args.out, epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
            lr_drop_epoch=args.lr_drop_epoch, lr_after=args.lr_after, grid=args.grid,
            config=config, seed=args.seed, resume=not args.no_resume, workers=args.workers,
            progress=not args.quiet, limit_train=args.limit_train, limit_val=args.limit_val,
            patience=args.patience, threads=args.threads, family=args.family,
        )
    except DatasetError as err:
        print(f"ompl-belief train: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"interrupted: rerun the same command to resume from {args.out}/checkpoint.pt",
              file=sys.stderr)
        return 130
    m = summary["val_metrics"]
    print(f"best epoch {summary['best_epoch']} of {summary['epochs_run']}"
          f"{' (early stop)' if summary['stopped_early'] else ''}: val BCE "
          f"{summary['best_val_loss']:.5f}, IoU {m.get('val_iou', float('nan')):.3f}, Dice "
          f"{m.get('val_dice', float('nan')):.3f}, waypoint coverage "
          f"{m.get('val_waypoint_coverage', float('nan')):.3f}; {summary['num_params']} params, "
          f"median epoch {summary['epoch_time_s_median'] or 0:.1f} s")
    print(f"weights: {summary['weights']}")
    return 0


def _cmd_evaluate(args) -> int:
    from ..dataset.format import DatasetError
    from .metrics import evaluate
    from .weights import WeightsError

    try:
        res = evaluate(args.weights, args.data, args.split, args.family,
                       threshold=args.threshold, limit=args.limit, progress=not args.quiet)
    except (DatasetError, WeightsError) as err:
        print(f"ompl-belief evaluate: error: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(res, indent=1, sort_keys=True))
        return 0
    fam = res["family"] or "all"
    print(f"{res['split']}/{fam}: {res['n']} examples at {res['grid'][0]}x{res['grid'][1]}, "
          f"threshold {res['threshold']:g}")
    for key in ("bce", "iou", "dice", "iou_pooled", "dice_pooled", "waypoint_coverage",
                "path_coverage", "full_path_coverage"):
        if key in res:
            print(f"  {key:<20s} {res[key]:.4f}")
    return 0


def add_learning_commands(subparsers) -> None:
    """Register ``train``, ``evaluate``, ``figures`` and ``export`` on an ``argparse``
    subparsers object.

    Each sub-command sets ``func(args) -> int`` (exit code).
    """
    t = subparsers.add_parser("train", help="train the path-density U-Net on a dataset")
    t.add_argument("data", metavar="DATA", help="dataset directory (with train and val splits)")
    t.add_argument("--out", required=True, metavar="RUN",
                   help="run directory: checkpoint.pt, best.pt, metrics.json, loss_curve.png")
    t.add_argument("--epochs", type=positive_int, default=40,
                   help="total epochs (default 40; early stopping may end sooner)")
    t.add_argument("--batch-size", type=positive_int, default=32, help="default 32")
    t.add_argument("--lr", type=positive_float, default=1e-4, help="Adam learning rate (default 1e-4)")
    t.add_argument("--lr-drop-epoch", type=positive_int, default=100,
                   help="use --lr-after after this many epochs (default 100)")
    t.add_argument("--lr-after", type=positive_float, default=1e-5, help="default 1e-5")
    t.add_argument("--grid", type=grid_shape, default=(64, 64), help="N1xN2 (default 64x64)")
    t.add_argument("--depth", type=positive_int, default=3, help="U-Net depth D (default 3)")
    t.add_argument("--base-channels", type=positive_int, default=16, help="default 16")
    t.add_argument("--convs-per-block", type=positive_int, default=1, help="default 1")
    t.add_argument("--alpha-channel", action="store_true",
                   help="add the information weight (bits) as input channel A: one model for "
                        "datasets labelled at several alphas (dataset generate --alpha-bits ...)")
    t.add_argument("--seed", type=nonneg_int, default=1, help="default 1")
    t.add_argument("--patience", type=positive_int, default=20,
                   help="early-stopping patience in epochs (default 20)")
    t.add_argument("--threads", type=positive_int, default=None,
                   help="torch threads (default: available CPUs; use 1 on a busy machine)")
    t.add_argument("--workers", type=nonneg_int, default=0,
                   help="DataLoader workers for the one-off rendering (default 0)")
    t.add_argument("--family", default=None, help="only this scene family")
    t.add_argument("--limit-train", type=positive_int, default=None, help="first N train examples")
    t.add_argument("--limit-val", type=positive_int, default=None, help="first N val examples")
    t.add_argument("--no-resume", action="store_true",
                   help="start over even if RUN/checkpoint.pt exists")
    t.add_argument("--quiet", action="store_true", help="no progress bars")
    t.set_defaults(func=_cmd_train)

    e = subparsers.add_parser("evaluate", help="BCE, IoU, Dice and waypoint coverage of weights")
    e.add_argument("weights", metavar="WEIGHTS",
                   help="weights file (RUN/best.pt) or DEFAULT for the packaged model")
    e.add_argument("data", metavar="DATA", help="dataset directory")
    e.add_argument("--split", default="test", help="default test")
    e.add_argument("--family", choices=("literature", "circle"), default=None,
                   help="only this scene family (default: all of the split)")
    e.add_argument("--threshold", type=float, default=0.5, help="density threshold (default 0.5)")
    e.add_argument("--limit", type=positive_int, default=None, help="first N examples")
    e.add_argument("--json", action="store_true", help="print the metrics as JSON")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(func=_cmd_evaluate)

    add_figure_commands(subparsers)

    x = subparsers.add_parser(
        "export", help="write weights as an ONNX file for ONNX Runtime (extra [onnx])")
    x.add_argument("weights", metavar="WEIGHTS",
                   help="weights file (RUN/best.pt) or DEFAULT for the packaged model")
    x.add_argument("--out", required=True, metavar="FILE.onnx", help="output ONNX file")
    x.set_defaults(func=_cmd_export)


def _cmd_figures(args) -> int:
    import os

    import numpy as np

    from ..dataset.format import DatasetError
    from ..dataset.loader import load_examples
    from .figures import plot_circle_study, plot_predictions
    from .weights import WeightsError, as_model

    try:
        model = as_model(args.weights)
        examples = load_examples(args.data, args.split, args.family)
        if not examples:
            raise DatasetError(f"no examples in split {args.split!r} family {args.family!r} "
                               f"of {args.data}")
        rng = np.random.default_rng(args.seed)
        count = min(args.count, len(examples))
        picked = sorted(rng.choice(len(examples), size=count, replace=False).tolist())
        chosen = [examples[k] for k in picked]
        os.makedirs(args.out, exist_ok=True)
        pred = plot_predictions(model, chosen, os.path.join(args.out, "predictions.png"),
                                threshold=args.threshold)
        circle = plot_circle_study(model, chosen[0].problem, args.seed,
                                   os.path.join(args.out, "circle_study.png"),
                                   radius=args.radius, threshold=args.threshold)
    except (DatasetError, WeightsError, FileNotFoundError) as err:
        print(f"ompl-belief figures: error: {err}", file=sys.stderr)
        return 2
    print(pred)
    print(circle)
    return 0


def _cmd_export(args) -> int:
    from .export import export_onnx
    from .weights import WeightsError, as_model

    try:
        model = as_model(args.weights)
        meta = export_onnx(model, args.out)
    except (WeightsError, FileNotFoundError, ImportError, RuntimeError) as err:
        print(f"ompl-belief export: error: {err}", file=sys.stderr)
        return 2
    print(f"{args.out}: ONNX ({meta['format']}), grid {meta['grid'][0]}x{meta['grid'][1]}, "
          f"weights sha256 {meta['state_sha256'][:12]}..., checked against PyTorch")
    return 0


def add_figure_commands(subparsers) -> None:
    """Register ``figures`` (prediction vs label, circle study) on an ``argparse`` subparsers
    object; sets ``func(args) -> int``."""
    f = subparsers.add_parser(
        "figures", help="prediction-vs-label and circle-study PNGs of weights on a dataset")
    f.add_argument("weights", metavar="WEIGHTS",
                   help="weights file (RUN/best.pt) or DEFAULT for the packaged model")
    f.add_argument("data", metavar="DATA", help="dataset directory")
    f.add_argument("--out", required=True, metavar="DIR",
                   help="output directory: predictions.png, circle_study.png")
    f.add_argument("--split", default="test", help="default test")
    f.add_argument("--family", choices=("literature", "circle"), default="literature",
                   help="scene family (default literature)")
    f.add_argument("--count", type=positive_int, default=4,
                   help="examples (rows) of predictions.png (default 4)")
    f.add_argument("--seed", type=nonneg_int, default=1,
                   help="picks the examples and the circle of the circle study (default 1)")
    f.add_argument("--radius", type=positive_float, default=0.1,
                   help="circle radius of the circle study (default 0.1)")
    f.add_argument("--threshold", type=float, default=0.5, help="density threshold (default 0.5)")
    f.set_defaults(func=_cmd_figures)
