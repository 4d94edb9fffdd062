"""Command line: ``ompl-belief demo | plan | doctor | dataset ... | train | evaluate``."""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path
from typing import List, Optional

from . import _ompl
from ._argtypes import positive_float, positive_int
from .belief import alpha_from_bits

__all__ = ["main"]


def _report(label: str, result, problem) -> str:
    from .verify import verify_path

    if not result.solved:
        return f"{label}: no solution within {result.time:.1f} s ({result.num_nodes} nodes)"
    check = verify_path(problem, result.means, result.covs)
    status = "verified" if check.ok else "VERIFICATION FAILED: " + "; ".join(check.violations[:3])
    return (f"{label}: cost {result.cost:.4f} = length {result.length:.4f} + alpha * "
            f"{result.info_gain:.3f} nats, {len(result.means)} waypoints, {result.num_nodes} "
            f"nodes, {result.time:.2f} s, {status}")


def cmd_demo(args) -> int:
    from dataclasses import replace

    from .planning import plan
    from .plotting import plot_plans
    from .scenes import default_problem

    base = default_problem()
    plans = []
    failed = False
    for alpha_bits in (0.0, 0.1, 0.3):
        problem = replace(base, alpha=alpha_from_bits(alpha_bits))
        result = plan(problem, "ri-rrtstar", time_limit=args.time, seed=args.seed,
                      max_nodes=args.nodes, progress=not args.quiet)
        label = f"alpha = {alpha_bits:g} bits/unit"
        print(_report(label, result, problem))
        if result.solved:
            plans.append((label, result.means, result.covs))
        else:
            failed = True
    plot_plans(base, plans, args.out)
    print(f"figure written to {args.out}")
    return 1 if failed else 0


def cmd_plan(args) -> int:
    from .planning import plan
    from .plotting import plot_plans
    from .problem import load_problem

    problem = load_problem(args.problem)
    configure = None
    if args.learned_sampler:
        from .learning.sampler import use_learned_sampler

        def configure(setup):
            used = use_learned_sampler(setup, args.learned_sampler,
                                       uniform_fraction=args.uniform_fraction)
            print(f"learned sampler: density {used.predict_s * 1e3:.1f} ms, mixture of "
                  f"{used.mixture.n_components_} in {used.fit_s * 1e3:.1f} ms, "
                  f"{100 * used.uniform_fraction:.0f} % uniform samples")
    result = plan(problem, args.planner, time_limit=args.time, seed=args.seed,
                  max_nodes=args.nodes, progress=not args.quiet, configure=configure)
    print(_report(args.planner, result, problem))
    if args.out:
        Path(args.out).write_text(json.dumps(result.to_dict(), indent=1))
        print(f"path written to {args.out}")
    if args.plot and result.solved:
        plot_plans(problem, [(args.planner, result.means, result.covs)], args.plot)
        print(f"figure written to {args.plot}")
    return 0 if result.solved else 2


def cmd_doctor(args) -> int:
    import importlib.metadata as md

    print(f"python      {platform.python_version()} ({sys.executable})")
    print(f"platform    {platform.platform()}")
    for dist in ("ompl-belief", "ompl", "numpy", "python-fcl", "scikit-learn", "torch",
                 "matplotlib"):
        try:
            version = md.version(dist)
        except md.PackageNotFoundError:
            version = "not installed"
        print(f"{dist:<12}{version}")
    libs = _ompl.mapped_libompl()
    print(f"libompl     {len(libs)} copy mapped: " + ", ".join(libs))
    print(f"import fix  {'active' if _ompl.IMPORT_FIX_ACTIVE else 'INACTIVE (ompl imported first)'}")
    ok = len(libs) == 1 and _ompl.IMPORT_FIX_ACTIVE
    print("status      " + ("ok" if ok else "PROBLEM: expect a crash at exit"))
    return 0 if ok else 1


def build_parser() -> argparse.ArgumentParser:
    from .planning import PLANNERS

    parser = argparse.ArgumentParser(prog="ompl-belief", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="show OMPL's info log")
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="plan the embedded default problem for alpha in "
                                       "{0, 0.1, 0.3} bits and write a figure")
    demo.add_argument("--out", default="demo.png", help="figure path (default demo.png)")
    demo.add_argument("--time", type=positive_float, default=20.0,
                      help="time limit per plan in seconds (default 20)")
    demo.add_argument("--nodes", type=positive_int, default=3000,
                      help="RI-RRT* node budget per plan (default 3000)")
    demo.add_argument("--seed", type=positive_int, default=1)
    demo.add_argument("--quiet", action="store_true", help="no progress bars")
    demo.set_defaults(func=cmd_demo)

    p = sub.add_parser("plan", help="plan one problem file (YAML or JSON)")
    p.add_argument("problem", help="problem file (format: see README)")
    p.add_argument("--planner", choices=PLANNERS, default="ri-rrtstar")
    p.add_argument("--time", type=positive_float, default=10.0, help="seconds (default 10)")
    p.add_argument("--nodes", type=positive_int, default=None,
                   help="RI-RRT* node budget (default: time limit only)")
    p.add_argument("--seed", type=positive_int, default=None)
    p.add_argument("--learned-sampler", nargs="?", const="DEFAULT", default=None,
                   metavar="WEIGHTS", help="draw samples from the U-Net path density (packaged "
                   "model, or a weights file)")
    p.add_argument("--uniform-fraction", type=float, default=0.2,
                   help="share of uniform samples with --learned-sampler (default 0.2)")
    p.add_argument("--plot", default=None, help="write a PNG of the path")
    p.add_argument("--out", default=None, help="write the path as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_plan)

    doctor = sub.add_parser("doctor", help="versions, libompl copies and the import fix")
    doctor.set_defaults(func=cmd_doctor)

    from .dataset.cli import add_dataset_commands
    from .learning.cli import add_learning_commands

    add_dataset_commands(sub)
    add_learning_commands(sub)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _ompl.ou.setLogLevel(_ompl.ou.LOG_INFO if args.verbose else _ompl.ou.LOG_WARN)
    try:
        code = args.func(args)
    except (ValueError, FileNotFoundError) as err:
        print(f"ompl-belief: error: {err}", file=sys.stderr)
        code = 2
    sys.stdout.flush()
    sys.stderr.flush()
    return code


if __name__ == "__main__":
    sys.exit(main())
