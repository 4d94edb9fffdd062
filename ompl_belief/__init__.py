"""ompl-belief: Gaussian belief-space planning for minimum-sensing navigation on OMPL.

Import this package before any ``ompl`` module: :mod:`ompl_belief._ompl` fixes the OMPL 1.7.0
wheel's double ``libompl`` load (a crash at exit) and is the only place that imports OMPL.
"""

from . import _ompl  # noqa: F401  (must come first)
from .belief import alpha_from_bits, alpha_to_bits, chi2_quantile
from .goal import BeliefGoal
from .objective import MinimumSensingObjective
from .planner import RIRRTstar
from .planning import PLANNERS, BeliefSetup, PlanResult, make_simple_setup, plan
from .problem import Problem, TargetBox, load_problem, save_problem
from .scenes import circle_variant, default_problem, literature_scene, narrow_passage_problem
from .seeding import seed_everything
from .space import BeliefStateSampler, BeliefStateSpace, belief_to_state, state_to_belief
from .validity import BeliefMotionValidator, BeliefValidityChecker
from .verify import VerificationReport, verify_path
from .obstacles import Circle, ConvexPolygon, box
from .world import World

__version__ = "0.1.0"

__all__ = [
    "alpha_from_bits", "alpha_to_bits", "chi2_quantile",
    "BeliefStateSpace", "BeliefStateSampler", "belief_to_state", "state_to_belief",
    "MinimumSensingObjective", "BeliefGoal", "BeliefValidityChecker", "BeliefMotionValidator",
    "RIRRTstar", "World", "ConvexPolygon", "Circle", "box",
    "Problem", "TargetBox", "load_problem", "save_problem", "literature_scene",
    "circle_variant", "default_problem", "narrow_passage_problem",
    "BeliefSetup", "PlanResult", "PLANNERS", "make_simple_setup", "plan",
    "verify_path", "VerificationReport", "seed_everything",
]
