"""Reproducible micro-benchmark of the belief collision checks (seeded).

Run:  python benchmarks/bench_validity.py [--repeats N] [--edges N]

Prints median times per call for the scalar, FCL and batched state checks, batched and single
swept-edge checks, OMPL's si.checkMotion through BeliefMotionValidator, and the measured
false-reject rate of World.motions_valid against the dense oracle (tests/oracle.py, lambda
step 1e-4) on random edges.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))

import ompl_belief  # noqa: E402,F401  (OMPL import shim first)
import oracle  # noqa: E402
from ompl_belief._ompl import ob  # noqa: E402
from ompl_belief.validity import BeliefMotionValidator, BeliefValidityChecker  # noqa: E402
from ompl_belief.obstacles import ConvexPolygon  # noqa: E402
from ompl_belief.world import World  # noqa: E402

from _timing import median_seconds  # noqa: E402  (sibling script module)

CHI2 = 4.605
W3 = np.array([1e-3, 0.0, 1e-3])


def median_us(fn, repeats: int) -> float:
    return 1e6 * median_seconds(fn, repeats)


def random_edges(rng, world, n, max_len=0.3, p_lo=1e-6, p_hi=1e-3):
    X0 = rng.uniform(0, 1, (4 * n, 2))
    P0 = oracle.random_cov(rng, 4 * n, p_lo, p_hi)
    ok = world.ellipses_valid(X0, P0, CHI2)
    X0, P0 = X0[ok][:n], P0[ok][:n]
    L = rng.uniform(0.0, max_len, len(X0))
    th = rng.uniform(0, 2 * math.pi, len(X0))
    X1 = X0 + L[:, None] * np.stack([np.cos(th), np.sin(th)], 1)
    return X0, P0, X1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2000)
    ap.add_argument("--edges", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    R = args.repeats

    world = World([ConvexPolygon(oracle.random_triangle(rng)) for _ in range(5)])
    print(f"scene: 5 random triangles in [0,1]^2, chi2={CHI2}, W=1e-3 I, seed={args.seed}")

    X, P = rng.uniform(0, 1, (1000, 2)), oracle.random_cov(rng, 1000, 1e-6, 1e-2)
    xs = [tuple(map(float, X[i])) for i in range(50)]
    ps = [tuple(map(float, P[i])) for i in range(50)]
    k = [0]

    def scal():
        i = k[0] = (k[0] + 1) % 50
        world.ellipse_valid(xs[i], ps[i], CHI2)

    def fclq():
        i = k[0] = (k[0] + 1) % 50
        world.ellipse_valid_fcl(xs[i], ps[i], CHI2)

    print(f"ellipse_valid (scalar, floats)      {median_us(scal, R):9.1f} us")
    print(f"ellipse_valid_fcl                   {median_us(fclq, R):9.1f} us")
    print(f"ellipses_valid batch of 1000        {median_us(lambda: world.ellipses_valid(X, P, CHI2), R // 4):9.1f} us")

    X0, P0, X1 = random_edges(rng, world, 30)
    print(f"motions_valid batch of 30           {median_us(lambda: world.motions_valid(X0, P0, X1, W3, CHI2), R):9.1f} us"
          f"   ({int(world.motions_valid(X0, P0, X1, W3, CHI2).sum())}/30 valid)")
    j = [0]

    def single():
        i = j[0] = (j[0] + 1) % 30
        world.motions_valid(X0[i : i + 1], P0[i : i + 1], X1[i : i + 1], W3, CHI2)

    print(f"motions_valid single edge           {median_us(single, R):9.1f} us")

    # OMPL round trip
    space = ob.RealVectorStateSpace(5)
    bounds = ob.RealVectorBounds(5)
    for i, (lo, hi) in enumerate([(-1, 2), (-1, 2), (0, 0.1), (-0.1, 0.1), (0, 0.1)]):
        bounds.setLow(i, lo)
        bounds.setHigh(i, hi)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    checker = BeliefValidityChecker(si, world, CHI2)
    mv = BeliefMotionValidator(si, world, CHI2, W3)
    si.setStateValidityChecker(checker)
    si.setMotionValidator(mv)
    si.setup()
    states = []
    for i in range(30):
        a = ob.State(space)
        b = ob.State(space)
        for q, v in enumerate([*X0[i], *P0[i]]):
            a[q] = float(v)
        for q, v in enumerate([*X1[i], *P0[i]]):
            b[q] = float(v)
        states.append((a, b))

    def ompl_cm():
        i = j[0] = (j[0] + 1) % 30
        a, b = states[i]
        si.checkMotion(a(), b())

    def ompl_iv():
        i = j[0] = (j[0] + 1) % 30
        si.isValid(states[i][0]())

    print(f"si.isValid (BeliefValidityChecker)  {median_us(ompl_iv, R):9.1f} us")
    print(f"si.checkMotion (BeliefMotionValid.) {median_us(ompl_cm, R):9.1f} us")

    # false-reject rate vs the dense oracle (lambda step 1e-4), triangles + circles
    tot = fa = fr = oacc = 0
    t_val = t_or = 0.0
    per = 200
    for s in range(int(math.ceil(args.edges / per))):
        w = oracle.random_scene(rng, 5, 2)
        E0, Q0, E1 = random_edges(rng, w, per, p_hi=1e-2)
        for W in (W3, np.array([2e-2, 5e-3, 1e-2])):
            t = time.perf_counter()
            v = w.motions_valid(E0, Q0, E1, W, CHI2)
            t_val += time.perf_counter() - t
            t = time.perf_counter()
            o = ~oracle.edges_collide(w, E0, Q0, E1, W, CHI2, step=1e-4)
            t_or += time.perf_counter() - t
            tot += len(v)
            fa += int((v & ~o).sum())
            fr += int((~v & o).sum())
            oacc += int(o.sum())
    print(f"vs dense oracle (step 1e-4): {tot} edges (W=1e-3 I and W=[2e-2,5e-3,1e-2], 5 triangles + 2 circles)")
    print(f"  false accepts {fa}; false rejects {fr} = {fr / max(oacc, 1):.3%} of {oacc} oracle-valid edges"
          f" ({fr / max(tot, 1):.3%} of all)")
    print(f"  motions_valid {t_val / tot * 1e6:.1f} us/edge in batches of {per}; oracle {t_or / tot * 1e3:.1f} ms/edge")


if __name__ == "__main__":
    main()
