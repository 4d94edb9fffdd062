"""One-call planning on a :class:`~ompl_belief.problem.Problem`, in OMPL's SimpleSetup idiom.

``make_simple_setup(problem)`` composes the belief space, validity checker, motion validator,
goal and objective on an ``og.SimpleSetup`` (kept alive by the returned
:class:`BeliefSetup`); ``plan(problem, planner=...)`` runs one planner and returns a
:class:`PlanResult` of plain numpy data (safe to send across processes; OMPL objects are not).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, List, Optional, Tuple, Union

import numpy as np

from ._ompl import ob, og
from .belief import info_gain, pack, propagate
from .goal import BeliefGoal
from .objective import MinimumSensingObjective
from .planner import RIRRTstar
from .space import BeliefStateSpace, belief_to_state, read_state
from .validity import BeliefMotionValidator, BeliefValidityChecker

__all__ = ["PLANNERS", "BeliefSetup", "PlanResult", "make_simple_setup", "plan", "path_cost"]

#: Planner names accepted by :func:`plan` and the CLI.
PLANNERS = ("ri-rrtstar", "rrtstar", "prm")


@dataclass
class PlanResult:
    """A planned belief path as plain data.

    ``means`` (n, 2) and ``covs`` (n, 3, packed P11, P12, P22) are the waypoint beliefs from
    start to goal; ``cost = length + alpha * info_gain`` recomputed from the waypoints
    (``info_gain`` in nats); ``time`` is the wall time of the solve in seconds.
    """

    solved: bool
    means: np.ndarray
    covs: np.ndarray
    cost: float
    length: float
    info_gain: float
    planner: str
    time: float
    num_nodes: int
    first_solution_time: Optional[float] = None
    cost_history: List[Tuple[float, float]] = field(default_factory=list)
    seed: Optional[int] = None

    def to_dict(self) -> dict:
        """JSON-able dictionary (``means``/``covs`` as nested lists)."""
        return {
            "solved": self.solved,
            "planner": self.planner,
            "seed": self.seed,
            "cost": self.cost,
            "length": self.length,
            "info_gain_nats": self.info_gain,
            "time_s": self.time,
            "num_nodes": self.num_nodes,
            "first_solution_time_s": self.first_solution_time,
            "cost_history": [list(c) for c in self.cost_history],
            "means": self.means.tolist(),
            "covs": self.covs.tolist(),
        }


def path_cost(means, covs, alpha: float, W3) -> Tuple[float, float, float]:
    """``(cost, length, info_gain_nats)`` of a belief path (covs packed, (n, 3))."""
    means = np.asarray(means, dtype=float)
    covs = np.asarray(covs, dtype=float)
    if len(means) < 2:
        return 0.0, 0.0, 0.0
    seg = np.hypot(*(means[1:] - means[:-1]).T)
    prior = propagate(covs[:-1], seg, W3)
    info = info_gain(prior, covs[1:])
    return float(np.sum(seg + alpha * info)), float(np.sum(seg)), float(np.sum(info))


class BeliefSetup:
    """An ``og.SimpleSetup`` for a belief problem, plus every Python object OMPL points to.

    Attributes: ``problem``, ``space`` (:class:`BeliefStateSpace`), ``ss`` (og.SimpleSetup),
    ``si``, ``checker``, ``motion_validator``, ``goal``, ``objective``, ``start``,
    ``planner`` (after :meth:`set_planner`) and ``learned_sampling`` (after
    :func:`~ompl_belief.learning.sampler.use_learned_sampler`).

    Parameters
    ----------
    problem : Problem
    p_min, p_max : float
        Covariance eigenvalue range of the belief sampler (units squared).
    seed : int, optional
        Local seed of every RNG this setup creates (sampler, goal sampler, RI-RRT*), so a run
        is reproducible in any process; ``None`` uses OMPL's global seed.
    """

    def __init__(self, problem, p_min: float = 1e-6, p_max: float = 1e-2,
                 seed: Optional[int] = None):
        self.problem = problem
        self.seed = seed
        world = problem.world
        chi2 = problem.chi2
        W3 = tuple(float(v) for v in pack(problem.W))
        self.space = BeliefStateSpace(world.lo, world.hi, p_min, p_max)
        self.space.set_seed(seed)
        self.ss = og.SimpleSetup(self.space)
        self.si = self.ss.getSpaceInformation()
        self.checker = BeliefValidityChecker(self.si, world, chi2)
        self.ss.setStateValidityChecker(self.checker)
        self.motion_validator = BeliefMotionValidator(self.si, world, chi2, W3)
        self.si.setMotionValidator(self.motion_validator)
        self.start = belief_to_state(self.space, problem.start_mean, problem.start_cov, "start")
        self.ss.setStartState(self.start)
        self.goal = BeliefGoal(self.si, problem.target, chi2,
                               seed=None if seed is None else seed + 7919)
        self.ss.setGoal(self.goal)
        self.objective = MinimumSensingObjective(self.si, problem.alpha, problem.W,
                                                 target=problem.target, chi2=chi2)
        self.ss.setOptimizationObjective(self.objective)
        self.planner = None
        self.planner_name = None
        self.learned_sampling = None  # set by ompl_belief.learning.use_learned_sampler

    def set_planner(self, planner: Union[str, "ob.Planner"] = "ri-rrtstar") -> "ob.Planner":
        """Attach a planner by name (one of :data:`PLANNERS`) or an ``ob.Planner`` instance.

        OMPL's PRM treats edges as undirected, so with ``"prm"`` the motion validator accepts
        an edge only if it is collision-free in both directions.
        """
        si = self.si
        self.motion_validator.symmetric = False
        if isinstance(planner, str):
            name = planner.lower()
            if name == "ri-rrtstar":
                planner = RIRRTstar(si)
                if self.seed is not None:
                    planner.set_seed(self.seed + 104729)
            elif name == "rrtstar":
                planner = og.RRTstar(si)
                planner.setRange(0.15)
            elif name == "prm":
                planner = og.PRM(si)
                self.motion_validator.symmetric = True
            else:
                raise ValueError(f"unknown planner {planner!r}; choose one of {PLANNERS}")
            self.planner_name = name
        else:
            self.planner_name = planner.getName()
        self.planner = planner
        self.ss.setPlanner(planner)
        return planner

    def solve(self, time_limit: float, progress: bool = False) -> "ob.PlannerStatus":
        """Solve for ``time_limit`` seconds (OMPL's termination semantics). With
        ``progress=True`` a progress bar shows elapsed time and the best cost."""
        if not (time_limit > 0 and math.isfinite(time_limit)):
            raise ValueError(f"time_limit must be a positive number of seconds, got {time_limit!r}")
        if self.planner is None:
            self.set_planner()
        if not progress:
            return self.ss.solve(float(time_limit))
        return self._solve_with_progress(float(time_limit))

    def _solve_with_progress(self, time_limit: float):
        """Solve in slices of at most 0.5 s, updating a bar of nodes (RI-RRT* with a node
        budget) or of seconds, with the best cost so far."""
        from tqdm import tqdm

        planner = self.planner
        by_nodes = isinstance(planner, RIRRTstar) and planner.max_nodes is not None
        if by_nodes:
            bar = tqdm(total=planner.max_nodes, initial=min(planner.nodes_added,
                                                            planner.max_nodes),
                       unit="node", desc=self.planner_name)
        else:
            bar = tqdm(total=round(time_limit, 1), unit="s", desc=self.planner_name,
                       bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s "
                                  "{postfix}")
        status = None
        start = time.perf_counter()
        with bar:
            while True:
                left = time_limit - (time.perf_counter() - start)
                if left <= 0:
                    break
                status = self.ss.solve(min(0.5, left))
                if by_nodes:
                    bar.update(min(planner.nodes_added, planner.max_nodes) - bar.n)
                else:
                    bar.update(round(min(time.perf_counter() - start, time_limit) - bar.n, 3))
                if self.ss.haveExactSolutionPath():
                    bar.set_postfix_str(f"best cost {self.solution_cost():.4f}")
                if by_nodes and planner.nodes_added >= planner.max_nodes:
                    break
        return status

    def solution_beliefs(self) -> Tuple[np.ndarray, np.ndarray]:
        """``(means (n, 2), covs (n, 3))`` of the current exact solution path."""
        if not self.ss.haveExactSolutionPath():
            return np.empty((0, 2)), np.empty((0, 3))
        path = self.ss.getSolutionPath()
        rows = np.array([read_state(path.getState(i)) for i in range(path.getStateCount())])
        return rows[:, :2].copy(), rows[:, 2:].copy()

    def solution_cost(self) -> float:
        """Cost of the current solution path recomputed from its beliefs (``inf`` if none)."""
        means, covs = self.solution_beliefs()
        if len(means) == 0:
            return math.inf
        return path_cost(means, covs, self.problem.alpha, self.objective.W3)[0]

    def result(self, elapsed: float) -> PlanResult:
        """The current solution as a :class:`PlanResult`."""
        means, covs = self.solution_beliefs()
        solved = len(means) > 0
        cost, length, info = path_cost(means, covs, self.problem.alpha, self.objective.W3) \
            if solved else (math.inf, math.inf, math.inf)
        planner = self.planner
        if isinstance(planner, RIRRTstar):
            num_nodes = planner.nodes_added
            first = planner.first_solution_time
            history = [(t, c) for t, _, c in planner.cost_history]
        else:
            data = ob.PlannerData(self.si)
            planner.getPlannerData(data)
            num_nodes = data.numVertices()
            first, history = None, []
        return PlanResult(solved, means, covs, cost, length, info, self.planner_name, elapsed,
                          num_nodes, first, history, self.seed)


def make_simple_setup(problem, planner: Union[str, "ob.Planner", None] = "ri-rrtstar",
                      seed: Optional[int] = None, **space_kwargs) -> BeliefSetup:
    """Build a :class:`BeliefSetup` for ``problem`` with ``planner`` attached (``None``:
    attach later with :meth:`BeliefSetup.set_planner`)."""
    setup = BeliefSetup(problem, seed=seed, **space_kwargs)
    if planner is not None:
        setup.set_planner(planner)
    return setup


def plan(problem, planner: str = "ri-rrtstar", time_limit: float = 10.0,
         seed: Optional[int] = None, max_nodes: Optional[int] = None, progress: bool = False,
         configure: Optional[Callable[[BeliefSetup], None]] = None) -> PlanResult:
    """Plan a belief path for ``problem`` and return it as plain data.

    Parameters
    ----------
    problem : Problem
    planner : {"ri-rrtstar", "rrtstar", "prm"}
    time_limit : float
        Seconds of planning (RI-RRT* may stop earlier at ``max_nodes``).
    seed : int, optional
        Local seed for every RNG involved; RI-RRT* runs are then bit-for-bit reproducible in
        any process. OMPL's own planners also draw from OMPL's process-wide RNG: call
        :func:`~ompl_belief.seed_everything` first for those.
    max_nodes : int, optional
        RI-RRT* node budget (nodes added in total).
    progress : bool
        Show a progress bar.
    configure : callable, optional
        Called with the :class:`BeliefSetup` before solving (e.g. to plug in a sampler).
    """
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; choose one of {PLANNERS}")
    setup = make_simple_setup(problem, planner, seed=seed)
    if max_nodes is not None:
        if planner != "ri-rrtstar":
            raise ValueError("max_nodes applies to planner='ri-rrtstar' only")
        setup.planner.max_nodes = int(max_nodes)
    if configure is not None:
        configure(setup)
    t0 = time.perf_counter()
    setup.solve(time_limit, progress=progress)
    return setup.result(time.perf_counter() - t0)

