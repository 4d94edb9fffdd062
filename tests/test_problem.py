"""Tests for ompl_belief.problem and ompl_belief.scenes: validation, file format, generators,
narrow passage."""

import copy
import json

import numpy as np
import pytest
import yaml

from ompl_belief.belief import alpha_from_bits, chi2_quantile
from ompl_belief.problem import FORMAT, Problem, TargetBox, load_problem
from ompl_belief.scenes import (circle_variant, default_problem, literature_scene,
                                narrow_passage_bounds, narrow_passage_problem)
from ompl_belief.obstacles import Circle, box
from ompl_belief.world import World

CHI2 = chi2_quantile(0.9)


def _kwargs(**over):
    kw = dict(
        world=World([box((0.4, 0.4), (0.6, 0.6))]),
        start_mean=[0.1, 0.1],
        start_cov=1e-9 * np.eye(2),
        target=TargetBox((0.85, 0.85), (0.95, 0.95)),
        alpha=0.5,
        W=1e-3 * np.eye(2),
        confidence=0.9,
        name="t",
    )
    kw.update(over)
    return kw


# ----------------------------------------------------------------------------- TargetBox


def test_target_box_contains_and_distance():
    t = TargetBox((0.0, 0.0), (1.0, 2.0))
    p = 0.1**2 / CHI2  # ellipse half-width 0.1
    assert t.contains_belief((0.5, 1.0), (p, 0.0, p), CHI2)
    assert t.contains_belief((0.1, 1.0), (p, 0.0, p), CHI2)
    assert not t.contains_belief((0.09, 1.0), (p, 0.0, p), CHI2)
    assert t.contains_belief((0.5, 1.0), np.diag([p, p]), CHI2)
    assert not t.contains_belief((0.5, 1.0), (-p, 0.0, p), CHI2)
    X = np.array([[0.5, 1.0], [0.1, 1.0], [0.09, 1.0], [0.5, 1.95]])
    P3 = np.tile([p, 0.0, p], (4, 1))
    assert t.contains_beliefs(X, P3, CHI2).tolist() == [True, True, False, False]
    assert t.distance((0.5, 0.5)) == 0.0
    assert t.distance((-3.0, 6.0)) == pytest.approx(5.0)
    assert t.distance((1.5, 1.0)) == pytest.approx(0.5)


def test_target_box_max_cov_eig():
    t = TargetBox((0.0, 0.0), (1.0, 1.0), max_cov_eig=1e-4)
    assert t.contains_belief((0.5, 0.5), (1e-5, 0.0, 1e-5), CHI2)
    assert not t.contains_belief((0.5, 0.5), (2e-4, 0.0, 1e-5), CHI2)
    assert t.contains_beliefs([[0.5, 0.5]] * 2, [[1e-5, 0, 1e-5], [2e-4, 0, 1e-5]], CHI2).tolist() \
        == [True, False]


@pytest.mark.parametrize(
    "args, match",
    [
        (((0.5, 0.0), (0.4, 1.0)), "lo < hi"),
        (((0.0, float("nan")), (1.0, 1.0)), "target lo"),
        (((0.0, 0.0), (1.0,)), "target hi"),
        (((0.0, 0.0), (1.0, 1.0), -1.0), "max_cov_eig"),
    ],
)
def test_target_box_errors(args, match):
    with pytest.raises(ValueError, match=match):
        TargetBox(*args)


# ----------------------------------------------------------------------------- Problem validation


def test_problem_fields_and_chi2():
    p = Problem(**_kwargs(W=2e-3, start_cov=1e-9))
    assert p.chi2 == pytest.approx(4.60517, rel=1e-5)
    assert p.W.shape == (2, 2) and p.W[0, 0] == 2e-3 and p.W[0, 1] == 0.0
    assert p.start_cov.shape == (2, 2)
    assert p.W3 == (2e-3, 0.0, 2e-3)
    assert p.replace(alpha=0.0).alpha == 0.0


@pytest.mark.parametrize(
    "over, match",
    [
        (dict(start_cov=[[1e-3, 0.0], [0.0, -1e-3]]), "start_cov is not positive definite"),
        (dict(start_cov=[[1e-3, 1e-4], [0.0, 1e-3]]), "start_cov is not symmetric"),
        (dict(start_cov=[[np.nan, 0.0], [0.0, 1e-3]]), "start_cov contains NaN"),
        (dict(start_mean=[0.5, 0.5]), "start_mean .* collides with obstacle/boundary"),
        (dict(start_mean=[1.5, 0.5]), "start_mean .* collides with obstacle/boundary"),
        (dict(start_mean=[0.35, 0.5], start_cov=1e-2 * np.eye(2)),
         "start confidence ellipse .* collides with obstacle/boundary; move the start or shrink "
         "start_cov"),
        (dict(start_mean=[0.02, 0.5], start_cov=1e-3 * np.eye(2)), "start confidence ellipse"),
        (dict(start_mean=[np.nan, 0.5]), "start_mean contains NaN"),
        (dict(target=TargetBox((0.9, 0.9), (1.1, 1.0))), "target box .* not inside the workspace"),
        (dict(target=TargetBox((0.45, 0.45), (0.55, 0.55))), "target box .* unreachable"),
        (dict(alpha=-0.1), "alpha must be a finite number >= 0"),
        (dict(alpha=float("nan")), "alpha must be finite"),
        (dict(confidence=1.0), "confidence must lie strictly between 0 and 1"),
        (dict(confidence=0.0), "confidence"),
        (dict(W=[[1e-3, 0.0], [0.0, 0.0]]), "W is not positive definite"),
        (dict(W=-1e-3), "W must be positive definite"),
        (dict(W=[[1e-3, 1e-4], [0.0, 1e-3]]), "W is not symmetric"),
    ],
)
def test_problem_errors(over, match):
    with pytest.raises(ValueError, match=match):
        Problem(**_kwargs(**over))


def test_problem_type_errors():
    with pytest.raises(TypeError, match="world"):
        Problem(**_kwargs(world="nope"))
    with pytest.raises(TypeError, match="target"):
        Problem(**_kwargs(target=((0, 0), (1, 1))))


def test_problem_is_frozen():
    p = default_problem()
    with pytest.raises(Exception):
        p.alpha = 1.0
    with pytest.raises(ValueError):
        p.start_mean[0] = 0.3  # read-only array


# ----------------------------------------------------------------------------- file format


def _all_problems():
    p = literature_scene(7)
    return [default_problem(), narrow_passage_problem(), p, circle_variant(p, 3),
            Problem(**_kwargs(target=TargetBox((0.85, 0.85), (0.95, 0.95), max_cov_eig=1e-4),
                              W=[[1e-3, 2e-4], [2e-4, 2e-3]], start_cov=[[1e-6, 1e-7], [1e-7, 2e-6]]))]


@pytest.mark.parametrize("idx", range(5))
def test_dict_round_trip(idx):
    p = _all_problems()[idx]
    d = p.to_dict()
    assert d["format"] == FORMAT
    json.dumps(d)  # plain data
    q = Problem.from_dict(d)
    assert q == p
    assert q.to_dict() == d
    np.testing.assert_array_equal(q.W, p.W)
    np.testing.assert_array_equal(q.start_cov, p.start_cov)
    assert q.alpha == p.alpha and q.target == p.target and q.name == p.name


@pytest.mark.parametrize("suffix", [".yaml", ".yml", ".json"])
def test_save_load_round_trip(tmp_path, suffix):
    for i, p in enumerate(_all_problems()):
        path = tmp_path / f"p{i}{suffix}"
        p.save(path)
        q = load_problem(path)
        assert q == p
        assert q.to_dict() == p.to_dict()


def test_alpha_bits_and_scalar_forms(tmp_path):
    d = default_problem().to_dict()
    del d["alpha"]
    d["alpha_bits"] = 0.3
    d["W"] = "1e-3"  # YAML 1.1 reads 1e-3 as a string
    d["start"]["cov"] = 1e-9
    p = Problem.from_dict(d)
    assert p.alpha == pytest.approx(alpha_from_bits(0.3))
    np.testing.assert_allclose(p.W, 1e-3 * np.eye(2))
    np.testing.assert_allclose(p.start_cov, 1e-9 * np.eye(2))
    path = tmp_path / "hand.yaml"
    path.write_text(
        "format: ompl-belief/problem@1\n"
        "workspace: {lo: [0, 0], hi: [1, 1]}\n"
        "obstacles:\n"
        "  - {type: box, lo: [0.4, 0.4], hi: [0.6, 0.6]}\n"
        "  - {type: circle, center: [0.2, 0.7], radius: 0.05}\n"
        "  - {type: triangle, vertices: [[0.6, 0.1], [0.8, 0.1], [0.7, 0.3]]}\n"
        "start: {mean: [0.1, 0.1], cov: 1e-9}\n"
        "target: {lo: [0.85, 0.85], hi: [0.95, 0.95], max_cov_eig: 1e-4}\n"
        "alpha_bits: 0.1\n"
        "W: 1e-3\n"
        "confidence: 0.9\n"
    )
    q = load_problem(path)
    assert len(q.world.obstacles) == 3 and q.target.max_cov_eig == 1e-4 and q.name == ""
    assert q.alpha == pytest.approx(alpha_from_bits(0.1))


def _bad(mutate):
    d = copy.deepcopy(default_problem().to_dict())
    mutate(d)
    return d


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d.update(alhpa=1.0), r"unknown key 'alhpa' \(did you mean 'alpha'\?\)"),
        (lambda d: d["start"].update(covv=1.0), r"start: unknown key 'covv'"),
        (lambda d: d["target"].update(max_eig=1.0), r"target: unknown key 'max_eig'"),
        (lambda d: d["obstacles"][0].update(radius=1.0), r"obstacles\[0\] \(polygon\): unknown key 'radius'"),
        (lambda d: d["obstacles"][0].update(type="hexagon"), r"obstacles\[0\]\.type"),
        (lambda d: d.pop("start"), "missing required key 'start'"),
        (lambda d: d["start"].pop("cov"), "start: missing required key 'cov'"),
        (lambda d: d.pop("confidence"), "missing required key 'confidence'"),
        (lambda d: d.pop("format"), "missing required key 'format'"),
        (lambda d: d.update(format="ompl-belief/problem@9"), "format: expected"),
        (lambda d: d.pop("alpha"), "missing required key 'alpha'"),
        (lambda d: d.update(alpha_bits=0.3), "not both"),
        (lambda d: d.update(alpha=-1.0), "alpha: must be >= 0"),
        (lambda d: (d.pop("alpha"), d.update(alpha_bits=-0.3)), "alpha_bits: must be >= 0"),
        (lambda d: d["start"].update(cov=[[1.0, 0.0], [0.0, -1.0]]), "start.cov: start.cov is not positive definite"),
        (lambda d: d["start"].update(mean=[0.1]), "start.mean"),
        (lambda d: d.update(W=[[1.0, 2.0], [2.0, 1.0]]), "W: W is not positive definite"),
        (lambda d: d.update(confidence=1.5), "confidence: must lie strictly between 0 and 1"),
        (lambda d: d.update(confidence="high"), "confidence must be a number"),
        (lambda d: d["workspace"].update(lo=[2, 2]), "workspace: needs lo < hi"),
        (lambda d: d["target"].update(lo=[0.99, 0.85]), "target: target box needs lo < hi"),
        (lambda d: d["start"].update(mean=[0.5, 0.5]), "start_mean .* collides"),
        (lambda d: d.update(name=3), "name: must be a string"),
    ],
)
def test_from_dict_errors(mutate, match):
    with pytest.raises(ValueError, match=match):
        Problem.from_dict(_bad(mutate))


def test_load_errors_name_the_file(tmp_path):
    d = _bad(lambda d: d["start"].update(cov=[[1.0, 0.5], [0.0, 1.0]]))
    path = tmp_path / "problem.yaml"
    path.write_text(yaml.safe_dump(d))
    with pytest.raises(ValueError, match=r"problem\.yaml: start\.cov: start\.cov is not symmetric"):
        load_problem(path)
    path = tmp_path / "typo.json"
    path.write_text(json.dumps(_bad(lambda d: d.update(confidense=0.9))))
    with pytest.raises(ValueError, match=r"typo\.json: unknown key 'confidense'"):
        load_problem(path)
    path = tmp_path / "broken.yaml"
    path.write_text("format: [unclosed\n")
    with pytest.raises(ValueError, match=r"broken\.yaml: not valid YAML"):
        load_problem(path)
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match=r"list\.yaml: expected a mapping"):
        load_problem(path)
    with pytest.raises(ValueError, match=r"p\.txt: unknown problem file suffix"):
        load_problem(tmp_path / "p.txt")
    with pytest.raises(FileNotFoundError):
        load_problem(tmp_path / "missing.yaml")


# ----------------------------------------------------------------------------- generators


def test_literature_scene_deterministic_and_valid():
    a = literature_scene(11)
    b = literature_scene(11)
    c = literature_scene(12)
    assert a.to_dict() == b.to_dict()
    assert a.to_dict() != c.to_dict()
    g1 = literature_scene(np.random.default_rng(5))
    g2 = literature_scene(np.random.default_rng(5))
    assert g1 == g2
    for seed in range(20):
        p = literature_scene(seed)
        assert len(p.world.obstacles) == 5
        assert all(len(o.vertices) == 3 for o in p.world.obstacles)
        assert p.target.lo.tolist() == [0.85, 0.85] and p.target.hi.tolist() == [0.95, 0.95]
        assert p.target.distance(p.start_mean) >= 0.3
        assert p.world.ellipse_valid(p.start_mean, p.start_cov3, p.chi2)
        np.testing.assert_array_equal(p.W, 1e-3 * np.eye(2))
        np.testing.assert_array_equal(p.start_cov, 1e-9 * np.eye(2))
        assert p.confidence == 0.9 and p.alpha == pytest.approx(alpha_from_bits(0.3))
        # obstacles keep clear of the target box
        u = np.linspace(0.85, 0.95, 11)
        grid = np.stack(np.meshgrid(u, u), -1).reshape(-1, 2)
        assert not p.world.contains_points(grid).any()
    assert literature_scene(3, n_triangles=2).world.obstacles.__len__() == 2


def test_circle_variant_deterministic_and_valid():
    base = literature_scene(4)
    a = circle_variant(base, 9)
    b = circle_variant(base, 9)
    c = circle_variant(base, 10)
    assert a == b and a != c
    assert len(a.world.obstacles) == len(base.world.obstacles) + 1
    circ = a.world.obstacles[-1]
    assert isinstance(circ, Circle) and circ.radius == 0.1
    assert np.hypot(*(circ.center - base.start_mean)) > 0.1
    assert base.target.distance(circ.center) > 0.1
    assert a.world.ellipse_valid(a.start_mean, a.start_cov3, a.chi2)
    assert a.name == base.name + "+circle"
    assert a.alpha == base.alpha and a.target == base.target


def test_default_problem_fixed_and_valid():
    p = default_problem()
    assert p == default_problem()
    assert p.name == "default" and len(p.world.obstacles) >= 3
    assert p.start_mean.tolist() == [0.1, 0.1]
    assert p.target.contains_belief(p.target.center, (1e-6, 0.0, 1e-6), p.chi2)


# ----------------------------------------------------------------------------- narrow passage


def test_narrow_passage_gap_exists():
    p = narrow_passage_problem()
    w = p.world
    b = narrow_passage_bounds()
    g = b["gap"]
    # A point in the gap is free, the walls beside it are not.
    assert not w.contains_points(np.array([[0.5, 0.5]]))[0]
    assert w.contains_points(np.array([[0.5, 0.5 + 0.6 * g], [0.5, 0.5 - 0.6 * g]])).all()
    # A tiny ellipse passes, one just wider than the gap does not.
    tiny = 0.5 * b["p_gap"]
    X = np.stack([np.linspace(0.45, 0.55, 21), np.full(21, 0.5)], 1)
    assert w.ellipses_valid(X, np.tile([tiny, 0.0, tiny], (21, 1)), p.chi2).all()
    big = 1.1**2 * b["p_gap"]
    assert not w.ellipse_valid((0.5, 0.5), (big, 0.0, big), p.chi2)
    # Without sensing, the ellipse at the gap entrance is far wider than the gap.
    assert b["radius_at_gap_no_sensing"] > 2 * g / 2
    assert not w.ellipse_valid((0.49, 0.5), (0.39e-3, 0.0, 0.39e-3), p.chi2)
    # The detour is open above the wall.
    assert not w.contains_points(np.array([[0.5, 0.85]]))[0]


def test_narrow_passage_arithmetic():
    b = narrow_passage_bounds()
    chi2 = b["chi2"]
    assert b["p_gap"] == pytest.approx((0.035 / 2) ** 2 / chi2)
    assert b["gap_info_y_lb"] == pytest.approx(0.5 * np.log((1e-9 + 0.39e-3) / b["p_gap"]))
    alpha = alpha_from_bits(0.3)
    assert b["gap_cost_lb"] == pytest.approx(0.75 + alpha * b["gap_info_lb"])
    assert b["detour_cost_ub"] == pytest.approx(b["detour_length"] + alpha * b["detour_info"])
    assert b["detour_cost_ub"] < b["gap_cost_lb"]  # alpha = 0.3 bits: detour is optimal
    assert b["detour_wins"] and b["alpha0_gap_wins"]
    assert b["gap_length_lb"] < b["shortest_detour_length"]  # alpha = 0: the gap wins
    b0 = narrow_passage_bounds(alpha=0.0)
    assert not b0["detour_wins"]
    # The certified detour really is collision-free with the world's own checker.
    p = narrow_passage_problem()
    pts = np.array(b["detour_waypoints"])
    seg = np.hypot(*np.diff(pts, axis=0).T)
    S = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.linspace(0.0, S[-1], 200)
    X = np.stack([np.interp(s, S, pts[:, 0]), np.interp(s, S, pts[:, 1])], 1)
    v = 1e-9 + 1e-3 * s
    assert p.world.ellipses_valid(X, np.stack([v, 0 * v, v], 1), p.chi2).all()
    assert p.target.contains_belief(pts[-1], (0.049**2 / chi2, 0.0, 0.049**2 / chi2), chi2)
    # Motion checks along the detour's edges (growing ellipses) agree.
    W3 = p.W3
    for i in range(3):
        p_from = 1e-9 + 1e-3 * S[i]
        assert p.world.motion_valid(pts[i], (p_from, 0.0, p_from), pts[i + 1], W3, p.chi2)
    assert narrow_passage_problem(alpha=0.0).alpha == 0.0
