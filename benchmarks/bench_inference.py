"""Benchmark U-Net inference latency on the CPU (not a test).

Measures, on an untrained default-config model (latency does not depend on the weights):

* one 64x64 problem: median time of ``encode_problem`` (O/T/I image), of the forward pass
  (``inference_mode``, sigmoid included) and of both together (``predict_problem``);
* a batch of 32 problems: encoding and forward separately, and per problem;

each for 1 and 2 intra-op threads (``torch.set_num_threads``), for eager PyTorch and, when
``onnxruntime`` is installed (extra ``[onnx]``), for the same weights exported to ONNX and run
by ONNX Runtime (the ratio eager / ONNX Runtime is printed). The target is <= 10 ms for one
problem (encode + forward). Timings on a machine busy with other work are pessimistic: say so
when reporting them.

Usage::

    python benchmarks/bench_inference.py [--repeats 50] [--grid 64] [--threads 1 2] [--no-onnx]
                                         [--json]
"""

from __future__ import annotations

import argparse
import json
import os

import torch

import ompl_belief  # noqa: F401  (OMPL import fix first)
from ompl_belief.learning import UNet, UNetConfig, encode_problem
from ompl_belief.learning.inference import encode_batch, num_threads, predict_images
from ompl_belief.scenes import literature_scene

from _timing import median_seconds  # noqa: E402  (sibling script module)


def _median_ms(fn, repeats: int, warmup: int = 3) -> float:
    return 1e3 * median_seconds(fn, repeats, warmup)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--grid", type=int, default=64)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--depth", type=int, default=UNetConfig().depth)
    ap.add_argument("--base-channels", type=int, default=UNetConfig().base_channels)
    ap.add_argument("--no-onnx", action="store_true", help="skip the ONNX Runtime rows")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    grid = (args.grid, args.grid)
    torch.manual_seed(0)
    model = UNet(UNetConfig(depth=args.depth, base_channels=args.base_channels)).eval()
    problems = [literature_scene(k) for k in range(args.batch)]
    one = problems[0]
    x1 = encode_problem(one, grid)[None]
    xb = encode_batch(problems, grid)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    res = {"grid": list(grid), "config": model.config.to_dict(), "num_params": model.num_params,
           "torch": torch.__version__, "cpus": os.cpu_count(), "loadavg_1min": load,
           "repeats": args.repeats, "single": {}, "batch": {}}
    res["single_encode_ms"] = _median_ms(lambda: encode_problem(one, grid), args.repeats)
    res["batch_encode_ms"] = _median_ms(lambda: encode_batch(problems, grid),
                                        max(5, args.repeats // 5))
    for t in args.threads:
        with num_threads(t):
            fwd = _median_ms(lambda: predict_images(model, x1, threads=t), args.repeats)
            both = _median_ms(lambda: predict_images(model, encode_problem(one, grid)[None],
                                                     threads=t), args.repeats)
            bfwd = _median_ms(lambda: predict_images(model, xb, threads=t),
                              max(5, args.repeats // 5))
        res["single"][str(t)] = {"forward_ms": fwd, "encode_plus_forward_ms": both}
        res["batch"][str(t)] = {"forward_ms": bfwd, "forward_per_problem_ms": bfwd / len(problems),
                                "encode_plus_forward_ms": bfwd + res["batch_encode_ms"]}
    runners = _onnx_runners(model, grid, args.threads) if not args.no_onnx else {}
    for t, runner in runners.items():
        fwd = _median_ms(lambda: predict_images(runner, x1), args.repeats)
        both = _median_ms(lambda: predict_images(runner, encode_problem(one, grid)[None]),
                          args.repeats)
        bfwd = _median_ms(lambda: predict_images(runner, xb), max(5, args.repeats // 5))
        res["single"][str(t)].update(onnx_forward_ms=fwd, onnx_encode_plus_forward_ms=both)
        res["batch"][str(t)].update(onnx_forward_ms=bfwd)
    if args.json:
        print(json.dumps(res, indent=1))
        return
    print(f"U-Net {model.config} ({model.num_params} params), grid {grid[0]}x{grid[1]}, "
          f"torch {torch.__version__}, {os.cpu_count()} CPUs, load avg {load:.2f}")
    print(f"encode one problem:          {res['single_encode_ms']:7.2f} ms")
    print(f"encode batch of {len(problems)}:          {res['batch_encode_ms']:7.2f} ms")
    for t in args.threads:
        s, b = res["single"][str(t)], res["batch"][str(t)]
        print(f"threads={t}: one problem forward {s['forward_ms']:6.2f} ms, encode+forward "
              f"{s['encode_plus_forward_ms']:6.2f} ms; batch {len(problems)} forward "
              f"{b['forward_ms']:7.2f} ms ({b['forward_per_problem_ms']:.2f} ms/problem)")
        if "onnx_forward_ms" in s:
            print(f"  ONNX Runtime:  one problem forward {s['onnx_forward_ms']:6.2f} ms "
                  f"(eager/ORT {s['forward_ms'] / s['onnx_forward_ms']:.2f}x), encode+forward "
                  f"{s['onnx_encode_plus_forward_ms']:6.2f} ms; batch forward "
                  f"{b['onnx_forward_ms']:7.2f} ms (eager/ORT "
                  f"{b['forward_ms'] / b['onnx_forward_ms']:.2f}x)")


def _onnx_runners(model, grid, threads):
    """ONNX Runtime sessions of ``model`` per thread count (empty without onnxruntime)."""
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        print("onnxruntime not installed (pip install 'ompl-belief[onnx]'): eager PyTorch only")
        return {}
    import tempfile

    from ompl_belief.learning.export import OnnxUNet, export_onnx

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "unet.onnx")
        export_onnx(model, path, grid=grid)
        return {t: OnnxUNet(path, threads=t) for t in threads}


if __name__ == "__main__":
    main()
