"""RI-RRT* and the OMPL baselines on belief problems, every path checked by the independent
verifier."""

import math
import time
from dataclasses import replace

import numpy as np
import pytest

from ompl_belief import belief as B
from ompl_belief._ompl import ob
from ompl_belief.objective import cost_to_go_lower_bound
from ompl_belief.planning import make_simple_setup, path_cost, plan
from ompl_belief.problem import Problem, TargetBox
from ompl_belief.scenes import default_problem, literature_scene, narrow_passage_problem
from ompl_belief.verify import verify_path
from ompl_belief.obstacles import box
from ompl_belief.world import World


def assert_verified(problem, result):
    assert result.solved, "planner found no solution"
    report = verify_path(problem, result.means, result.covs)
    assert report.ok, report.violations
    assert report.cost == pytest.approx(result.cost, rel=1e-9)


def test_ri_rrtstar_verified_on_random_literature_scenes():
    solved = 0
    for seed in range(1, 25):
        problem = literature_scene(seed)
        result = plan(problem, "ri-rrtstar", time_limit=10.0, seed=seed, max_nodes=800)
        if result.solved:
            assert_verified(problem, result)
            solved += 1
    assert solved >= 20, f"only {solved}/24 literature scenes solved with 800 nodes"


def test_same_seed_same_path_and_different_seed_differs():
    problem = default_problem()
    a = plan(problem, "ri-rrtstar", time_limit=10.0, seed=11, max_nodes=600)
    b = plan(problem, "ri-rrtstar", time_limit=10.0, seed=11, max_nodes=600)
    c = plan(problem, "ri-rrtstar", time_limit=10.0, seed=12, max_nodes=600)
    assert a.solved and b.solved
    np.testing.assert_array_equal(a.means, b.means)
    np.testing.assert_array_equal(a.covs, b.covs)
    assert a.cost == b.cost
    assert not (a.means.shape == c.means.shape and np.array_equal(a.means, c.means))


def test_information_weight_avoids_the_narrow_passage():
    """alpha = 0 threads the gap (shortest path); alpha = 0.3 bits detours over the wall.

    The wall occupies x in [0.49, 0.51] up to y = 0.63 with a 0.035 gap at y = 0.5
    (narrow_passage_problem); a path crossing the wall's x-range below y = 0.63 used the gap.
    """
    problem = narrow_passage_problem()

    def through_gap(result):
        m = result.means
        seg = np.linspace(0, 1, 50)[:, None, None]
        pts = (m[:-1][None] * (1 - seg) + m[1:][None] * seg).reshape(-1, 2)
        in_wall_x = (pts[:, 0] >= 0.49) & (pts[:, 0] <= 0.51)
        return bool(np.any(in_wall_x & (pts[:, 1] < 0.63)))

    p0 = replace(problem, alpha=0.0)
    p3 = replace(problem, alpha=B.alpha_from_bits(0.3))
    r0 = plan(p0, "ri-rrtstar", time_limit=60.0, seed=3, max_nodes=10000)
    r3 = plan(p3, "ri-rrtstar", time_limit=60.0, seed=3, max_nodes=10000)
    assert_verified(p0, r0)
    assert_verified(p3, r3)
    assert through_gap(r0), "alpha = 0 should take the short route through the gap"
    assert not through_gap(r3), "alpha = 0.3 bits should avoid the narrow gap"
    assert r3.length > r0.length


def test_anytime_costs_never_worse_and_above_lower_bound():
    problem = literature_scene(2)
    setup = make_simple_setup(problem, "ri-rrtstar", seed=5)
    costs = []
    for _ in range(4):
        setup.solve(0.5)
        costs.append(setup.planner.best_cost())
    finite = [c for c in costs if math.isfinite(c)]
    assert finite, "no solution after 2 s"
    assert all(b <= a + 1e-12 for a, b in zip(finite, finite[1:]))
    bound = cost_to_go_lower_bound([problem.start_mean], [B.pack(problem.start_cov)],
                                   problem.target, problem.chi2, problem.alpha,
                                   B.pack(problem.W))[0]
    assert finite[-1] >= bound
    history = [c for _, _, c in setup.planner.cost_history]
    assert all(b < a for a, b in zip(history, history[1:]))


def test_solve_clear_solve():
    problem = default_problem()
    setup = make_simple_setup(problem, "ri-rrtstar", seed=9)
    setup.planner.max_nodes = 400
    assert setup.solve(5.0)
    first = setup.solution_cost()
    setup.ss.clear()
    assert setup.planner.nodes_added == 0
    assert setup.solve(5.0)
    assert math.isfinite(setup.solution_cost()) and math.isfinite(first)


def test_returns_promptly_when_no_sample_is_valid():
    """Start boxed in by walls: nothing else is ever valid; solve must still honour ptc."""
    walls = [box((0.0, 0.0), (0.4, 0.38)), box((0.0, 0.42), (0.4, 1.0)),
             box((0.0, 0.38), (0.38, 0.42)), box((0.42, 0.38), (0.6, 0.42))]
    world = World(walls + [box((0.6, 0.0), (1.0, 0.7))])
    problem = Problem(world=world, start_mean=np.array([0.4, 0.4]), start_cov=1e-9 * np.eye(2),
                      target=TargetBox((0.85, 0.85), (0.95, 0.95)), alpha=0.5,
                      W=1e-3 * np.eye(2), confidence=0.9)
    setup = make_simple_setup(problem, "ri-rrtstar", seed=4)
    t0 = time.perf_counter()
    status = setup.solve(0.3)
    elapsed = time.perf_counter() - t0
    assert not setup.ss.haveExactSolutionPath()
    assert status.getStatus() == ob.PlannerStatus.TIMEOUT
    assert elapsed < 1.5


@pytest.mark.parametrize("planner", ["rrtstar", "prm"])
def test_ompl_baselines_return_verified_paths(planner):
    problem = default_problem()
    setup = make_simple_setup(problem, planner, seed=21)
    setup.solve(3.0)
    result = setup.result(3.0)
    assert_verified(problem, result)
    assert setup.space._samplers and sum(s.calls for s in setup.space._samplers) > 0
    assert setup.checker.calls > 0 and setup.motion_validator.calls > 0


def test_planner_data_matches_tree():
    problem = default_problem()
    setup = make_simple_setup(problem, "ri-rrtstar", seed=2)
    setup.planner.max_nodes = 300
    setup.solve(5.0)
    data = ob.PlannerData(setup.si)
    setup.planner.getPlannerData(data)
    X, P, cost, parent = setup.planner.tree()
    assert data.numVertices() == len(X)
    assert data.numEdges() == len(X) - 1
    assert data.numStartVertices() == 1


def test_tree_costs_are_consistent_after_rewiring():
    """Every node's cost equals its parent's cost plus D(parent -> node), recomputed."""
    problem = literature_scene(4)
    setup = make_simple_setup(problem, "ri-rrtstar", seed=8)
    setup.planner.max_nodes = 1500
    setup.solve(10.0)
    X, P, cost, parent = setup.planner.tree()
    W3 = B.pack(problem.W)
    child = np.arange(1, len(X))
    inc = B.edge_cost(X[parent[child]], P[parent[child]], X[child], P[child], problem.alpha, W3)
    np.testing.assert_allclose(cost[child], cost[parent[child]] + inc, rtol=1e-9, atol=1e-12)
    # every tree edge satisfies the chance constraint in its direction
    ok = problem.world.motions_valid(X[parent[child]], P[parent[child]], X[child], W3,
                                     problem.chi2)
    assert ok.all()
    assert problem.world.ellipses_valid(X, P, problem.chi2).all()


def test_objective_virtuals_and_admissible_cost_to_go():
    problem = default_problem()
    setup = make_simple_setup(problem, "ri-rrtstar", seed=6)
    setup.planner.max_nodes = 800
    setup.solve(10.0)
    obj = setup.objective
    path = setup.ss.getSolutionPath()
    s0, s1 = path.getState(0), path.getState(1)
    assert obj.stateCost(s0).value() == 0.0
    assert obj.motionCost(s0, s1).value() == pytest.approx(obj.motionCostHeuristic(s0, s1).value())
    assert obj.costToGo(s0, setup.goal).value() <= setup.solution_cost() + 1e-12
    assert not obj.isSymmetric()
    # OMPL computes the same path cost through the objective
    assert path.cost(obj).value() == pytest.approx(setup.solution_cost(), rel=1e-9)


def test_path_cost_helper_matches_sum_of_edges():
    rng = np.random.default_rng(0)
    means = rng.uniform(0, 1, (6, 2))
    covs = np.tile([1e-4, 0.0, 1e-4], (6, 1))
    cost, length, info = path_cost(means, covs, 0.7, (1e-3, 0, 1e-3))
    edges = B.edge_cost(means[:-1], covs[:-1], means[1:], covs[1:], 0.7, (1e-3, 0, 1e-3))
    assert cost == pytest.approx(edges.sum())
    assert cost == pytest.approx(length + 0.7 * info)


class CountingValidSampler:
    """A ValidStateSampler factory that counts calls (proves which hook a planner uses)."""

    def __init__(self, setup):
        from ompl_belief.space import BeliefStateSampler

        self.calls = 0
        self.alive = []
        outer = self

        class Sampler(ob.ValidStateSampler):
            def __init__(self, si):
                super().__init__(si)
                self.inner = BeliefStateSampler(setup.space)

            def sample(self, state):
                outer.calls += 1
                self.inner.sampleUniform(state)
                return True

            def sampleNear(self, state, near, distance):
                outer.calls += 1
                self.inner.sampleUniformNear(state, near, distance)
                return True

        def alloc(si):
            sampler = Sampler(si)
            self.alive.append(sampler)
            return sampler

        self.allocator = ob.ValidStateSamplerAllocator(alloc)
        setup.si.setValidStateSamplerAllocator(self.allocator)


@pytest.mark.parametrize("name, uses_valid_sampler", [
    ("RRTstar", False), ("InformedRRTstar", False), ("LazyPRMstar", False),
    ("PRM", True), ("PRMstar", True), ("RIRRTstar", False),
])
def test_which_planner_draws_through_which_sampler_hook(name, uses_valid_sampler):
    """The README's table: every planner draws through the space's StateSampler allocator;
    PRM and PRM* also through the ValidStateSampler allocator."""
    from ompl_belief._ompl import og
    from ompl_belief.planner import RIRRTstar

    setup = make_simple_setup(default_problem(), planner=None, seed=3)
    counter = CountingValidSampler(setup)
    planner = RIRRTstar(setup.si) if name == "RIRRTstar" else getattr(og, name)(setup.si)
    setup.set_planner(planner)
    setup.solve(0.3)
    state_calls = sum(s.calls for s in setup.space._samplers)
    assert state_calls > 0
    assert (counter.calls > 0) == uses_valid_sampler
