"""OMPL integration of BeliefValidityChecker and BeliefMotionValidator."""

import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
import oracle  # noqa: E402

from ompl_belief._ompl import ob  # noqa: E402
from ompl_belief.validity import BeliefMotionValidator, BeliefValidityChecker  # noqa: E402
from ompl_belief.obstacles import box  # noqa: E402
from ompl_belief.world import World  # noqa: E402

CHI2 = 4.605
W3 = (1e-3, 0.0, 1e-3)


class Setup:
    """Keeps Python references alive (OMPL only stores raw pointers)."""

    def __init__(self, world, symmetric=False, W=W3):
        self.world = world
        self._keep = []
        self.space = ob.RealVectorStateSpace(5)
        bounds = ob.RealVectorBounds(5)
        for i, (lo, hi) in enumerate([(0, 1), (0, 1), (0, 0.1), (-0.1, 0.1), (0, 0.1)]):
            bounds.setLow(i, lo)
            bounds.setHigh(i, hi)
        self.space.setBounds(bounds)
        self.si = ob.SpaceInformation(self.space)
        self.checker = BeliefValidityChecker(self.si, world, CHI2)
        self.mv = BeliefMotionValidator(self.si, world, CHI2, W, symmetric=symmetric)
        self.si.setStateValidityChecker(self.checker)
        self.si.setMotionValidator(self.mv)
        self.si.setup()

    def state(self, vals):
        """A new scoped state (keep it alive while OMPL uses its raw pointer ``s()``)."""
        s = ob.State(self.space)
        for i, v in enumerate(vals):
            s[i] = float(v)
        self._keep.append(s)
        return s


def test_ompl_calls_checker_and_validator():
    rng = np.random.default_rng(0)
    S = Setup(oracle.random_scene(rng, 5, 1))
    a = S.state([0.05, 0.05, 1e-5, 0, 1e-5])
    b = S.state([0.1, 0.06, 1e-5, 0, 1e-5])
    S.si.isValid(a())
    S.si.checkMotion(a(), b())
    assert S.checker.calls > 0 and S.mv.calls > 0


def test_checker_rejects_bad_covariances():
    S = Setup(World([box([0.4, 0.4], [0.6, 0.6])]))
    assert S.si.isValid(S.state([0.1, 0.1, 1e-4, 0, 1e-4])())
    assert not S.si.isValid(S.state([0.1, 0.1, 1e-4, 2e-4, 1e-4])())  # indefinite
    assert not S.si.isValid(S.state([0.1, 0.1, -1e-4, 0, 1e-4])())
    assert not S.si.isValid(S.state([0.1, 0.1, float("nan"), 0, 1e-4])())
    assert not S.si.isValid(S.state([0.5, 0.5, 1e-4, 0, 1e-4])())  # inside the box
    assert not S.si.isValid(S.state([0.005, 0.5, 1e-4, 0, 1e-4])())  # leaves the workspace
    c = S.checker.clearance(S.state([0.2, 0.5, 1e-4, 0, 1e-4])())
    assert c == pytest.approx(0.2 - math.sqrt(CHI2 * 1e-4), abs=1e-12)


def test_check_motion_matches_world():
    rng = np.random.default_rng(1)
    world = oracle.random_scene(rng, 5, 2)
    S = Setup(world)
    n = 400
    X0 = rng.uniform(0, 1, (n, 2))
    X1 = X0 + rng.uniform(-0.25, 0.25, (n, 2))
    X1 = np.clip(X1, 0.0, 1.0)
    P0 = oracle.random_cov(rng, n, 1e-6, 1e-3)
    P1 = oracle.random_cov(rng, n, 1e-6, 1e-3)
    ok = world.ellipses_valid(X0, P0, CHI2)
    X0, X1, P0, P1 = X0[ok], X1[ok], P0[ok], P1[ok]
    expect = world.motions_valid(X0, P0, X1, W3, CHI2) & world.ellipses_valid(X1, P1, CHI2)
    got = []
    for i in range(len(X0)):
        s1 = S.state([*X0[i], *P0[i]])
        s2 = S.state([*X1[i], *P1[i]])
        got.append(S.si.checkMotion(s1(), s2()))
    got = np.array(got)
    # the end-state test is FCL's; it equals the exact numpy test away from tangency
    assert (got == expect).mean() >= 0.999
    assert S.mv.calls == len(X0)
    assert S.mv.rejections == int((~got).sum())
    assert 0 < got.sum() < len(got)


def test_direction_and_symmetric_mode():
    world = World([box([0.62, 0.0], [1.0, 1.0])])
    W = (1e-2, 0.0, 1e-2)
    far = [0.2, 0.5, 1e-5, 0, 1e-5]
    near = [0.55, 0.5, 1e-5, 0, 1e-5]
    S = Setup(world, W=W)
    assert not S.si.checkMotion(S.state(far)(), S.state(near)())
    assert S.si.checkMotion(S.state(near)(), S.state(far)())
    Ssym = Setup(world, symmetric=True, W=W)
    assert not Ssym.si.checkMotion(Ssym.state(near)(), Ssym.state(far)())
    assert not Ssym.si.checkMotion(Ssym.state(far)(), Ssym.state(near)())
    # the end state itself must be valid
    bad_end = [0.3, 0.5, 1e-4, 0, -1e-4]
    assert not S.si.checkMotion(S.state(far)(), S.state(bad_end)())


def test_check_motion_python_direct_and_last_valid_overload():
    world = World([box([0.4, 0.0], [0.6, 0.8])])
    S = Setup(world)
    a = S.state([0.2, 0.5, 1e-5, 0, 1e-5])
    b = S.state([0.8, 0.5, 1e-5, 0, 1e-5])
    assert S.mv.checkMotion(a(), b()) is False
    assert S.mv.checkMotion(a(), S.state([0.3, 0.5, 1e-5, 0, 1e-5])()) is True
