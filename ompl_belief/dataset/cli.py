"""``ompl-belief dataset generate | show | stats`` (argparse); imports stay light until run."""

from __future__ import annotations

import argparse
import json
import sys

from .._argtypes import grid_shape, nonneg_int, positive_float, positive_int

__all__ = ["add_dataset_commands"]


def _alpha_bits(text: str):
    """``"0.3"`` -> 0.3 bits as cost per nat; ``"0,0.3,1"`` -> a list (multi-alpha subset).
    Validated by the generator's own check (finite, >= 0)."""
    from ..belief import alpha_from_bits
    from .generate import _check_alpha

    try:
        per_nat = [alpha_from_bits(float(t)) for t in text.split(",") if t.strip()]
        return _check_alpha(per_nat if "," in text else per_nat[0])
    except (ValueError, IndexError):
        raise argparse.ArgumentTypeError(
            f"expected finite information weights >= 0 in bits like 0.3 or 0,0.3,1, got {text!r}"
        ) from None


def _cmd_generate(args) -> int:
    from .format import DatasetError
    from .generate import generate

    try:
        summary = generate(
            args.out, args.scenes, args.seed, workers=args.workers, family=args.family,
            split=args.split, node_budget=args.node_budget, time_limit=args.time_limit,
            executor=args.executor, address=args.address, progress=not args.quiet,
            shard_size=args.shard_size, alpha=args.alpha_bits,
        )
    except (DatasetError, ImportError) as err:
        print(f"ompl-belief dataset generate: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: finished shards are kept; rerun the same command to resume",
              file=sys.stderr)
        return 130
    c = summary["cost"]
    print(f"{args.split}/{args.family}: {summary['examples']} examples from {summary['scenes']} "
          f"scenes, {summary['failures']} failures ({100 * summary['failure_rate']:.1f} %) "
          f"{summary['failure_reasons'] or ''}")
    if c:
        print(f"  cost mean {c['mean']:.4f} std {c['std']:.4f} min {c['min']:.4f} median "
              f"{c['median']:.4f} max {c['max']:.4f}; plan time mean "
              f"{summary['plan_time_s']['mean']:.2f} s; wall {summary['wall_time_s']:.1f} s; "
              f"{summary['bytes'] / 1e6:.2f} MB; shards written {summary['shards_written']}, "
              f"skipped {summary['shards_skipped']}")
    return 0


def _cmd_show(args) -> int:
    from .format import DatasetError
    from .report import show

    try:
        path = show(args.dir, args.index, args.out, shape=args.shape, split=args.split,
                    family=args.family)
    except DatasetError as err:
        print(f"ompl-belief dataset show: error: {err}", file=sys.stderr)
        return 2
    print(path)
    return 0


def _cmd_stats(args) -> int:
    from .format import DatasetError
    from .report import format_stats, stats

    try:
        s = stats(args.dir)
    except DatasetError as err:
        print(f"ompl-belief dataset stats: error: {err}", file=sys.stderr)
        return 2
    print(json.dumps(s, indent=1) if args.json else format_stats(s))
    return 0


def add_dataset_commands(subparsers) -> argparse.ArgumentParser:
    """Register ``dataset {generate, show, stats}`` on an argparse ``subparsers`` object.

    Each leaf sets ``func`` (``args.func(args) -> int`` exit code).
    """
    from .generate import DEFAULT_NODE_BUDGET, DEFAULT_SHARD_SIZE, DEFAULT_TIME_LIMIT, EXECUTORS, FAMILIES

    ds = subparsers.add_parser("dataset", help="generate, inspect and summarise training datasets")
    sub = ds.add_subparsers(dest="dataset_command", metavar="{generate,show,stats}")
    sub.required = True

    g = sub.add_parser("generate", help="label random scenes with RI-RRT* (parallel, resumable)")
    g.add_argument("--scenes", type=positive_int, required=True, help="number of scenes in this subset")
    g.add_argument("--out", required=True, help="dataset directory (created; shared by subsets)")
    g.add_argument("--workers", type=positive_int, default=2, help="worker processes (default 2)")
    g.add_argument("--seed", type=nonneg_int, required=True, help="base seed")
    g.add_argument("--family", choices=FAMILIES, default="literature")
    g.add_argument("--split", default="train", help="split name: train, val, test, ... (default train)")
    g.add_argument("--node-budget", type=positive_int, default=DEFAULT_NODE_BUDGET,
                   help=f"RI-RRT* nodes per scene (default {DEFAULT_NODE_BUDGET})")
    g.add_argument("--time-limit", type=positive_float, default=DEFAULT_TIME_LIMIT,
                   help=f"safety cap in seconds per scene (default {DEFAULT_TIME_LIMIT:g})")
    g.add_argument("--alpha-bits", type=_alpha_bits, default=None, metavar="A[,B,...]",
                   help="information weight in bits (default 0.3); a comma list makes a "
                        "multi-alpha subset (scene k uses one of them, chosen by its seed)")
    g.add_argument("--executor", choices=EXECUTORS, default="process")
    g.add_argument("--address", default=None, help="Ray cluster address (--executor ray)")
    g.add_argument("--shard-size", type=positive_int, default=DEFAULT_SHARD_SIZE,
                   help=f"scenes per shard (default {DEFAULT_SHARD_SIZE})")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=_cmd_generate)

    s = sub.add_parser("show", help="render O, T, I, L and the path of one example to a PNG")
    s.add_argument("dir")
    s.add_argument("--index", type=int, required=True, help="example position in the selection")
    s.add_argument("--out", required=True, help="PNG file to write")
    s.add_argument("--split", default=None)
    s.add_argument("--family", default=None)
    s.add_argument("--shape", type=grid_shape, default=(64, 64), help="N or N1xN2 (default 64x64)")
    s.set_defaults(func=_cmd_show)

    t = sub.add_parser("stats", help="print the dataset summary")
    t.add_argument("dir")
    t.add_argument("--json", action="store_true", help="machine-readable output")
    t.set_defaults(func=_cmd_stats)
    return ds
