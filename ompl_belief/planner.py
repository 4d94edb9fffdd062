"""RI-RRT*: rationally inattentive RRT* in Gaussian belief space, as an OMPL planner.

Per iteration (Pedram et al., ACC 2021; math doc section 4): sample a belief through
``si.allocStateSampler()`` (or, with probability ``goal_bias``, from the goal), steer from the
nearest node by the symmetric steering metric, shrink the covariance until the confidence
ellipse is collision-free, choose the parent among the near nodes by ``cost + D(z -> z_new)``
over collision-free edges, refine the new covariance losslessly, rewire near nodes through the
new node (edges checked in the ``z_new -> z_j`` direction) with cost propagation to all
descendants, and prune by branch-and-bound once a solution exists. ``solve`` is anytime: a
second call continues improving the same tree.

The inner loops are vectorised with numpy: costs and swept-ellipse collision checks of all
near neighbours are computed in one batch each. The fast path needs the package's own
:class:`~ompl_belief.validity.BeliefValidityChecker` (for the world and chi^2) and
:class:`~ompl_belief.objective.MinimumSensingObjective` (for alpha and W).
"""

from __future__ import annotations

import math
import time
from typing import List, Optional, Tuple

import numpy as np

from ._ompl import ob, og, ou
from .belief import edge_cost, edge_cost_scalar, lossless_refinement_scalar, steering_distance
from .objective import (MinimumSensingObjective, cost_to_go_lower_bound,
                        cost_to_go_lower_bound_scalar)
from .space import BeliefStateSpace, read_state, write_state
from .validity import BeliefValidityChecker

__all__ = ["RIRRTstar"]


class RIRRTstar(ob.Planner):
    """Information-geometric RRT* over :class:`~ompl_belief.space.BeliefStateSpace`.

    Parameters (attributes, set before ``solve``)
    ---------------------------------------------
    range : float
        Maximum steering step in the steering metric (default 0.15).
    goal_bias : float
        Probability of sampling from the goal region when it can be sampled (default 0.05).
    gamma, r_max : float
        Near radius ``min(r_max, gamma * sqrt(log n / n))`` (defaults 2.0, 0.3).
    max_shrinks : int
        Halvings of the steered covariance tried to make its ellipse valid (default 12).
    prune_every : int
        Iterations between branch-and-bound passes once a solution exists (default 200).
    max_nodes : int or None
        Stop ``solve`` once this many nodes have been added in total (the termination
        condition still applies). ``None``: only the termination condition stops it.
    informed, max_rejections : bool, int
        After the first solution, redraw samples whose admissible lower bound through them
        reaches the best cost (at most ``max_rejections`` redraws per iteration; defaults
        True, 64).
    """

    def __init__(self, si, name: str = "RIRRTstar"):
        super().__init__(si, name)
        self.range = 0.15
        self.goal_bias = 0.05
        self.gamma = 2.0
        self.r_max = 0.3
        self.max_shrinks = 12
        self.prune_every = 200
        self.max_nodes: Optional[int] = None
        self.informed = True
        self.max_rejections = 64
        self._rng = ou.RNG()
        self._reset()

    def set_seed(self, seed: int) -> None:
        """Local seed of the planner's own RNG (goal-bias draws), independent of OMPL's
        process-wide seed."""
        self._rng.setLocalSeed(int(seed))

    # ------------------------------------------------------------------ tree storage
    def _reset(self) -> None:
        cap = 1024
        self._X = np.empty((cap, 2))
        self._P = np.empty((cap, 3))
        self._cost = np.empty(cap)
        self._inc = np.empty(cap)
        self._parent = np.full(cap, -1, dtype=np.int64)
        self._children: List[List[int]] = []
        self._n = 0
        self._goal_nodes: List[int] = []
        self._best_goal = -1
        self.nodes_added = 0
        self.iterations = 0
        self.cost_history: List[Tuple[float, int, float]] = []  # (time s, nodes added, cost)
        self.first_solution_time: Optional[float] = None
        self._solve_time = 0.0
        self._pd_states: list = []
        self._sampler = None

    def clear(self) -> None:
        super().clear()
        self._reset()

    def _grow(self) -> None:
        cap = 2 * self._X.shape[0]
        for name in ("_X", "_P"):
            old = getattr(self, name)
            new = np.empty((cap, old.shape[1]))
            new[: self._n] = old[: self._n]
            setattr(self, name, new)
        for name in ("_cost", "_inc"):
            old = getattr(self, name)
            new = np.empty(cap)
            new[: self._n] = old[: self._n]
            setattr(self, name, new)
        parent = np.full(cap, -1, dtype=np.int64)
        parent[: self._n] = self._parent[: self._n]
        self._parent = parent

    def _add_node(self, x, y, p, parent: int, inc: float, cost: float) -> int:
        if self._n == self._X.shape[0]:
            self._grow()
        i = self._n
        self._X[i] = (x, y)
        self._P[i] = p
        self._parent[i] = parent
        self._inc[i] = inc
        self._cost[i] = cost
        self._children.append([])
        if parent >= 0:
            self._children[parent].append(i)
        self._n += 1
        self.nodes_added += 1
        return i

    # ------------------------------------------------------------------ context
    def _context(self):
        si = self.getSpaceInformation()
        pdef = self.getProblemDefinition()
        space = si.getStateSpace()
        if not isinstance(space, BeliefStateSpace):
            raise TypeError("RIRRTstar needs a BeliefStateSpace; build the problem with "
                            "ompl_belief.make_simple_setup or use BeliefStateSpace directly")
        checker = si.getStateValidityChecker()
        if not isinstance(checker, BeliefValidityChecker):
            raise TypeError("RIRRTstar needs a BeliefValidityChecker as the state validity "
                            f"checker, got {type(checker).__name__}")
        if not pdef.hasOptimizationObjective():
            raise ValueError("RIRRTstar needs a MinimumSensingObjective: call "
                             "pdef.setOptimizationObjective(MinimumSensingObjective(...))")
        objective = pdef.getOptimizationObjective()
        if not isinstance(objective, MinimumSensingObjective):
            raise TypeError("RIRRTstar needs a MinimumSensingObjective, got "
                            f"{type(objective).__name__}")
        return si, pdef, checker.world, checker.chi2, objective

    # ------------------------------------------------------------------ solve
    def solve(self, ptc):
        t_start = time.perf_counter()
        si, pdef, world, chi2, objective = self._context()
        alpha = objective.alpha
        W3 = np.asarray(objective.W3)
        Wt = objective.W3
        goal = pdef.getGoal()
        target = getattr(goal, "target", None)

        pis = self.getPlannerInputStates()
        st = pis.nextStart()
        while st is not None:
            if self._n == 0:
                x, y, a, b, c = read_state(st)
                if not si.isValid(st):
                    raise ValueError("start belief is invalid: its confidence ellipse collides "
                                     "with an obstacle or the workspace boundary")
                self._add_node(x, y, (a, b, c), -1, 0.0, 0.0)
                self._check_goal(0, goal, target, chi2, si)
            st = pis.nextStart()
        if self._n == 0:
            raise ValueError("RIRRTstar: the problem definition has no start state")

        if self._sampler is None:  # one sampler per tree: a continued solve continues its stream
            self._sampler = si.allocStateSampler()
        sampler = self._sampler
        can_sample_goal = hasattr(goal, "sampleGoal") and goal.canSample()
        rng_state = si.allocState()
        rng = self._rng
        step = self.range
        time_offset = self._solve_time

        while not ptc():
            if self.max_nodes is not None and self.nodes_added >= self.max_nodes:
                break
            self.iterations += 1
            if can_sample_goal and rng.uniform01() < self.goal_bias:
                goal.sampleGoal(rng_state)
                sx, sy, s0, s1, s2 = read_state(rng_state)
            else:
                sx, sy, s0, s1, s2 = self._sample(sampler, rng_state, target, chi2, alpha, Wt)
            n = self._n
            X = self._X[:n]
            P = self._P[:n]
            d_all = steering_distance((sx, sy), (s0, s1, s2), X, P)
            near_i = int(np.argmin(d_all))
            d_near = d_all[near_i]
            nx, ny = X[near_i]
            q0, q1, q2 = P[near_i]
            t = 1.0 if d_near <= step else step / d_near
            x = nx + t * (sx - nx)
            y = ny + t * (sy - ny)
            p = (q0 + t * (s0 - q0), q1 + t * (s1 - q1), q2 + t * (s2 - q2))
            # shrink the covariance until the ellipse is clear
            for _ in range(self.max_shrinks):
                if world.ellipse_valid((x, y), p, chi2):
                    break
                p = (0.5 * p[0], 0.5 * p[1], 0.5 * p[2])
            else:
                continue
            # near set by the steering metric
            d_new = steering_distance((x, y), p, X, P)
            radius = min(self.r_max, self.gamma * math.sqrt(math.log(n + 1) / (n + 1)))
            near = np.flatnonzero(d_new <= max(radius, 1e-12))
            if near.size == 0:
                near = np.array([int(np.argmin(d_new))])
            xn = np.array([x, y])
            pn = np.array(p)
            # choose parent
            inc = edge_cost(X[near], P[near], xn, pn, alpha, W3)
            total = self._cost[near] + inc
            order = np.argsort(total)
            k = self._first_valid(near[order], xn, W3, chi2, world)
            if k < 0:
                continue
            parent = int(near[order[k]])
            c_inc = float(inc[order[k]])
            # lossless refinement: same cost, smaller covariance
            dpar = math.hypot(x - X[parent, 0], y - X[parent, 1])
            ppar = P[parent]
            prior = (ppar[0] + dpar * Wt[0], ppar[1] + dpar * Wt[1], ppar[2] + dpar * Wt[2])
            p = lossless_refinement_scalar(prior, p)
            new = self._add_node(x, y, p, parent, c_inc, self._cost[parent] + c_inc)
            self._rewire(new, near[near != parent], alpha, W3, Wt, chi2, world)
            self._check_goal(new, goal, target, chi2, si)
            if self._goal_nodes:
                self._update_best(time_offset + time.perf_counter() - t_start)
                if self.iterations % self.prune_every == 0:
                    self._prune(target, chi2, alpha, W3)

        si.freeState(rng_state)
        self._solve_time = time_offset + time.perf_counter() - t_start
        if not self._goal_nodes:
            return ob.PlannerStatus(ob.PlannerStatus.TIMEOUT)
        self._update_best(self._solve_time)
        # Mark the solution optimised with its cost: without it OMPL ranks solutions by length.
        solution = ob.PlannerSolution(self._solution_path(si))
        solution.setPlannerName(self.getName())
        cost = self.best_cost()
        solution.setOptimized(objective, ob.Cost(cost), objective.isSatisfied(ob.Cost(cost)))
        pdef.addSolutionPath(solution)
        return ob.PlannerStatus(ob.PlannerStatus.EXACT_SOLUTION)

    # ------------------------------------------------------------------ pieces
    def _sample(self, sampler, state, target, chi2, alpha, Wt):
        """One belief from the space's sampler. Once a solution exists (and ``informed``),
        samples that cannot improve it are redrawn (up to ``max_rejections`` times): their
        lower bound ``D(start -> z) + h(z)`` (triangle inequality plus the admissible
        cost-to-go) already reaches the best cost. Samplers with a ``sample_batch(n)`` method
        are asked for candidates in vectorised batches of 32."""
        informed = self.informed and self._best_goal >= 0 and target is not None
        if informed and hasattr(sampler, "sample_batch"):
            return self._sample_informed_batch(sampler, target, chi2, alpha, Wt)
        sampler.sampleUniform(state)
        z = read_state(state)
        if not informed:
            return z
        best = self._cost[self._best_goal]
        x0 = self._X[0]
        p0 = self._P[0]
        root = ((x0[0], x0[1]), (p0[0], p0[1], p0[2]))
        lo, hi, max_eig = target.lo, target.hi, target.max_cov_eig
        for _ in range(self.max_rejections):
            lb = edge_cost_scalar(root[0], root[1], z, z[2:], alpha, Wt) + \
                cost_to_go_lower_bound_scalar(z, z[2:], lo, hi, max_eig, chi2, alpha, Wt)
            if lb < best:
                break
            sampler.sampleUniform(state)
            z = read_state(state)
        return z

    def _sample_informed_batch(self, sampler, target, chi2, alpha, Wt):
        best = self._cost[self._best_goal]
        W3 = np.asarray(Wt)
        X = P = None
        for _ in range(max(1, self.max_rejections // 32)):
            X, P = sampler.sample_batch(32)
            lb = edge_cost(self._X[0], self._P[0], X, P, alpha, W3) + \
                cost_to_go_lower_bound(X, P, target, chi2, alpha, W3)
            hit = np.flatnonzero(lb < best)
            if hit.size:
                k = int(hit[0])
                return (X[k, 0], X[k, 1], P[k, 0], P[k, 1], P[k, 2])
        return (X[-1, 0], X[-1, 1], P[-1, 0], P[-1, 1], P[-1, 2])

    def _first_valid(self, ranked: np.ndarray, xn, W3, chi2, world) -> int:
        """Position in ``ranked`` (best total cost first) of the first node with a
        collision-free edge to ``xn`` (-1 if none), checked lazily in growing batches
        (1, 4, 16, ...): usually the best candidate is valid."""
        first = int(ranked[0])
        if world.motion_valid(self._X[first], self._P[first], xn, W3, chi2):
            return 0
        start, size = 1, 4
        while start < ranked.size:
            chunk = ranked[start:start + size]
            valid = world.motions_valid(self._X[chunk], self._P[chunk],
                                        np.broadcast_to(xn, (chunk.size, 2)), W3, chi2)
            if valid.any():
                return start + int(np.argmax(valid))
            start += size
            size *= 4
        return -1

    def _rewire(self, new: int, near: np.ndarray, alpha, W3, Wt, chi2, world) -> None:
        if near.size == 0:
            return
        xn = self._X[new]
        pn = self._P[new]
        c_new = self._cost[new]
        inc = edge_cost(np.broadcast_to(xn, (near.size, 2)), np.broadcast_to(pn, (near.size, 3)),
                        self._X[near], self._P[near], alpha, W3)
        improve = c_new + inc < self._cost[near] - 1e-12 * (1.0 + self._cost[near])
        if not improve.any():
            return
        cand = near[improve]
        cand_inc = inc[improve]
        valid = world.motions_valid(np.broadcast_to(xn, (cand.size, 2)),
                                    np.broadcast_to(pn, (cand.size, 3)), self._X[cand], W3, chi2)
        for j, c_inc in zip(cand[valid].tolist(), cand_inc[valid].tolist()):
            old_parent = int(self._parent[j])
            self._children[old_parent].remove(j)
            self._children[new].append(j)
            self._parent[j] = new
            d = math.hypot(self._X[j, 0] - xn[0], self._X[j, 1] - xn[1])
            prior = (pn[0] + d * Wt[0], pn[1] + d * Wt[1], pn[2] + d * Wt[2])
            self._P[j] = lossless_refinement_scalar(prior, tuple(self._P[j]))
            self._inc[j] = c_inc
            self._cost[j] = c_new + c_inc
            self._propagate(j, alpha, W3)

    def _propagate(self, root: int, alpha, W3) -> None:
        """Recompute the costs below ``root``: its children's incoming edges (its covariance
        may have been refined), then deeper levels by accumulation."""
        level = self._children[root]
        if not level:
            return
        idx = np.array(level)
        self._inc[idx] = edge_cost(np.broadcast_to(self._X[root], (idx.size, 2)),
                                   np.broadcast_to(self._P[root], (idx.size, 3)),
                                   self._X[idx], self._P[idx], alpha, W3)
        while idx.size:
            self._cost[idx] = self._cost[self._parent[idx]] + self._inc[idx]
            nxt = [c for i in idx.tolist() for c in self._children[i]]
            idx = np.array(nxt, dtype=np.int64)

    def _check_goal(self, i: int, goal, target, chi2, si) -> None:
        if target is not None:
            inside = target.contains_belief(self._X[i], self._P[i], chi2)
        else:
            st = si.allocState()
            write_state(st, *self._X[i], *self._P[i])
            inside = goal.isSatisfied(st)
            si.freeState(st)
        if inside:
            self._goal_nodes.append(i)

    def _update_best(self, now: float) -> None:
        goals = np.array(self._goal_nodes, dtype=np.int64)
        best = int(goals[np.argmin(self._cost[goals])])
        new_cost = float(self._cost[best])
        if not self.cost_history or new_cost < self.cost_history[-1][2]:
            if self.first_solution_time is None:
                self.first_solution_time = now
            self.cost_history.append((now, self.nodes_added, new_cost))
        self._best_goal = best

    def _topological_order(self) -> np.ndarray:
        order = [0]
        k = 0
        while k < len(order):
            order.extend(self._children[order[k]])
            k += 1
        return np.array(order, dtype=np.int64)

    def _prune(self, target, chi2, alpha, W3) -> None:
        """Branch and bound: drop every node whose cost plus admissible cost-to-go reaches the
        best solution cost and that has no kept descendant."""
        if target is None:
            return
        n = self._n
        best = float(self._cost[self._best_goal])
        lb = self._cost[:n] + cost_to_go_lower_bound(self._X[:n], self._P[:n], target, chi2,
                                                     alpha, W3)
        keep = lb < best + 1e-9 * (1.0 + best)
        keep[0] = True
        order = self._topological_order()
        parent = self._parent
        for i in order[::-1].tolist():
            if keep[i] and i != 0:
                keep[parent[i]] = True
        if keep.all():
            return
        kept = np.flatnonzero(keep)
        remap = np.full(n, -1, dtype=np.int64)
        remap[kept] = np.arange(kept.size)
        m = kept.size
        self._X[:m] = self._X[kept]
        self._P[:m] = self._P[kept]
        self._cost[:m] = self._cost[kept]
        self._inc[:m] = self._inc[kept]
        new_parent = np.where(self._parent[kept] >= 0, remap[np.maximum(self._parent[kept], 0)], -1)
        self._parent[:m] = new_parent
        self._children = [[int(remap[c]) for c in self._children[i] if keep[c]]
                          for i in kept.tolist()]
        self._goal_nodes = [int(remap[g]) for g in self._goal_nodes if keep[g]]
        self._best_goal = int(remap[self._best_goal])
        self._n = m

    def _path_indices(self, end: int) -> List[int]:
        out = [end]
        while self._parent[out[-1]] >= 0:
            out.append(int(self._parent[out[-1]]))
        return out[::-1]

    def _solution_path(self, si) -> "og.PathGeometric":
        path = og.PathGeometric(si)
        st = si.allocState()
        for i in self._path_indices(self._best_goal):
            write_state(st, *self._X[i], *self._P[i])
            path.append(st)
        si.freeState(st)
        return path

    # ------------------------------------------------------------------ introspection
    def best_cost(self) -> float:
        """Cost of the best solution found so far (``inf`` before the first one)."""
        return float(self._cost[self._best_goal]) if self._best_goal >= 0 else math.inf

    def tree(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Copies of ``(means (n,2), covs (n,3), costs (n,), parents (n,))`` of the tree."""
        n = self._n
        return (self._X[:n].copy(), self._P[:n].copy(), self._cost[:n].copy(),
                self._parent[:n].copy())

    def getPlannerData(self, data) -> None:
        si = self.getSpaceInformation()
        for st in self._pd_states:
            si.freeState(st)
        self._pd_states = []
        for i in range(self._n):
            st = si.allocState()
            write_state(st, *self._X[i], *self._P[i])
            self._pd_states.append(st)
        goals = set(self._goal_nodes)
        index = []
        for i in range(self._n):
            v = ob.PlannerDataVertex(self._pd_states[i])
            if i == 0:
                index.append(data.addStartVertex(v))
            elif i in goals:
                index.append(data.addGoalVertex(v))
            else:
                index.append(data.addVertex(v))
        for i in range(1, self._n):
            data.addEdge(index[int(self._parent[i])], index[i])

