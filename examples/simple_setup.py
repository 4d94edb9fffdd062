"""Plan a belief path with RI-RRT* through OMPL's SimpleSetup, step by step.

Every piece is an OMPL class (state space, validity checker, motion validator, goal,
objective, planner) composed the usual OMPL way; ``make_simple_setup`` does the same in one
call. Run:  python examples/simple_setup.py
"""

import numpy as np

import ompl_belief as obl  # import before any ompl module (fixes the 1.7.0 wheel's exit crash)
from ompl_belief._ompl import og

# A problem: unit square, two obstacles, start bottom-left, target box top-right.
world = obl.World([obl.box((0.3, 0.0), (0.4, 0.6)),
                   obl.ConvexPolygon([(0.6, 0.4), (0.8, 0.5), (0.65, 1.0)])])
problem = obl.Problem(world=world, start_mean=[0.1, 0.1], start_cov=1e-9 * np.eye(2),
                      target=obl.TargetBox((0.85, 0.85), (0.95, 0.95)),
                      alpha=obl.alpha_from_bits(0.3),  # cost per nat
                      W=1e-3 * np.eye(2), confidence=0.9)
chi2 = problem.chi2  # 4.605 for 90 %

space = obl.BeliefStateSpace(world.lo, world.hi)           # states (x, y, P11, P12, P22)
space.set_seed(7)                                           # reproducible sampling
ss = og.SimpleSetup(space)
si = ss.getSpaceInformation()
checker = obl.BeliefValidityChecker(si, world, chi2)        # chi^2 ellipse misses obstacles
ss.setStateValidityChecker(checker)
motion = obl.BeliefMotionValidator(si, world, chi2, (1e-3, 0.0, 1e-3))  # swept, growing ellipse
si.setMotionValidator(motion)
start = obl.belief_to_state(space, problem.start_mean, problem.start_cov)
ss.setStartState(start)
goal = obl.BeliefGoal(si, problem.target, chi2)
ss.setGoal(goal)
objective = obl.MinimumSensingObjective(si, problem.alpha, problem.W, problem.target, chi2)
ss.setOptimizationObjective(objective)
planner = obl.RIRRTstar(si)
planner.max_nodes = 3000
ss.setPlanner(planner)

if ss.solve(10.0):
    path = ss.getSolutionPath()
    print(f"cost {path.cost(objective).value():.4f} over {path.getStateCount()} beliefs")
    for i in range(path.getStateCount()):
        mean, cov = obl.state_to_belief(path.getState(i))
        print(f"  x = {mean.round(3)}, sqrt(eig P) = {np.sqrt(np.linalg.eigvalsh(cov)).round(4)}")
    rows = np.array([[path.getState(i)[k] for k in range(5)] for i in range(path.getStateCount())])
    report = obl.verify_path(problem, rows[:, :2], rows[:, 2:])
    print("independent verification:", "ok" if report.ok else report.violations)
