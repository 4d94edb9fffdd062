"""Tests for ompl_belief.world: shapes, serialisation, state and swept-edge collision checks."""

import json
import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
import oracle  # noqa: E402

from ompl_belief.obstacles import Circle, ConvexPolygon, box  # noqa: E402
from ompl_belief.world import World  # noqa: E402

CHI2 = 4.605
W_LIT = np.array([1e-3, 0.0, 1e-3])
W_BIG = np.array([2e-2, 5e-3, 1e-2])


# ---------------------------------------------------------------------------- shapes / errors
def test_polygon_reordered_ccw_and_box():
    p = ConvexPolygon([[0, 0], [0, 1], [1, 0]])  # clockwise
    v = p.vertices
    area2 = np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
    assert area2 > 0
    b = box([0.1, 0.2], [0.3, 0.5])
    assert b.vertices.shape == (4, 2)
    assert np.allclose(b.vertices.min(0), [0.1, 0.2]) and np.allclose(b.vertices.max(0), [0.3, 0.5])


@pytest.mark.parametrize(
    "verts, match",
    [
        ([[0, 0], [1, 0], [1, 1], [0.9, 0.2]], "not strictly convex"),
        ([[0, 0], [1, 0], [0.5, 0.5], [1, 1], [0, 1]], "not strictly convex"),
        ([[0, 0], [1, 0], [float("nan"), 1]], "NaN or infinity"),
        ([[0, 0], [1, 0]], "at least 3 vertices"),
        ([[0, 0], [1, 0], [2, 0]], "zero signed area"),
        ([[0, 0], [0.5, 0], [1, 0], [0, 1]], "not strictly convex"),
        ([[0, 0], [1, 0], [1, 0], [0, 1]], "repeated"),
        ([0, 1, 2], "shape"),
        ([[0, 0], [1, 0], [0, 1], [1, 1]], "strictly convex|self-intersecting"),
    ],
)
def test_polygon_errors(verts, match):
    with pytest.raises(ValueError, match=match):
        ConvexPolygon(verts)


def test_circle_and_world_errors():
    with pytest.raises(ValueError, match="radius must be finite and > 0"):
        Circle([0.5, 0.5], -0.1)
    with pytest.raises(ValueError, match="radius must be finite and > 0"):
        Circle([0.5, 0.5], 0.0)
    with pytest.raises(ValueError, match="center contains NaN or infinity"):
        Circle([np.nan, 0.5], 0.1)
    with pytest.raises(ValueError, match="hi > lo"):
        World([], lo=(0, 0), hi=(1, 0))
    with pytest.raises(ValueError, match="World lo contains NaN or infinity"):
        World([], lo=(np.inf, 0), hi=(1, 1))
    with pytest.raises(ValueError, match="obstacle 1 must be a ConvexPolygon or Circle"):
        World([box([0, 0], [0.1, 0.1]), "triangle"])
    with pytest.raises(ValueError, match="hi > lo"):
        box([0.5, 0.5], [0.4, 0.6])
    w = World([box([0.2, 0.2], [0.3, 0.3])])
    with pytest.raises(ValueError, match="not positive semi-definite"):
        w.motions_valid([[0.1, 0.1]], [[1e-4, 0, 1e-4]], [[0.2, 0.1]], [1e-3, 2e-3, 1e-3], CHI2)


def test_from_dict_errors_name_index():
    d = {"obstacles": [{"type": "circle", "center": [0.5, 0.5], "radius": 0.1},
                       {"type": "polygon", "vertices": [[0, 0], [1, 0], [1, 1], [0.9, 0.2]]}]}
    with pytest.raises(ValueError, match=r"obstacle 1 \(polygon\).*not strictly convex"):
        World.from_dict(d)
    with pytest.raises(ValueError, match=r"obstacle 0 \(hexagon\): unknown type"):
        World.from_dict({"obstacles": [{"type": "hexagon"}]})
    with pytest.raises(ValueError, match=r"obstacle 0 \(circle\).*radius"):
        World.from_dict({"obstacles": [{"type": "circle", "center": [0, 0], "radius": -1}]})
    with pytest.raises(ValueError, match=r"obstacle 0 \(triangle\).*exactly 3"):
        World.from_dict({"obstacles": [{"type": "triangle", "vertices": [[0, 0], [1, 0], [1, 1], [0, 1]]}]})
    with pytest.raises(ValueError, match="bounds"):
        World.from_dict({"bounds": {"lo": [0, 0]}, "obstacles": []})


def test_dict_roundtrip_json():
    d = {
        "bounds": {"lo": [-1.0, 0.0], "hi": [2.0, 1.5]},
        "obstacles": [
            {"type": "triangle", "vertices": [[0.1, 0.1], [0.3, 0.1], [0.2, 0.3]]},
            {"type": "box", "lo": [0.5, 0.5], "hi": [0.7, 0.9]},
            {"type": "circle", "center": [1.5, 1.0], "radius": 0.2},
        ],
    }
    w = World.from_dict(d)
    out = json.loads(json.dumps(w.to_dict()))
    assert out["bounds"] == d["bounds"]
    assert [o["type"] for o in out["obstacles"]] == ["polygon", "polygon", "circle"]
    w2 = World.from_dict(out)
    assert w2.obstacles == w.obstacles
    assert np.array_equal(w2.lo, w.lo) and np.array_equal(w2.hi, w.hi)


# ---------------------------------------------------------------------------- contains_points
def test_contains_points_asymmetric():
    # box in the lower-right: x in [0.6, 0.9], y in [0.1, 0.3]; circle upper-left
    w = World([box([0.6, 0.1], [0.9, 0.3]), Circle([0.2, 0.8], 0.1)])
    pts = np.array([
        [0.7, 0.2],   # in box
        [0.2, 0.65],  # the transposed point (swap x, y of a box point region): free
        [0.2, 0.75],  # inside circle
        [0.8, 0.2],   # in box
        [0.2, 0.8],   # circle centre
        [0.8, 0.2 + 0.2],  # above the box: free
        [0.25, 0.25],  # free
        [-0.01, 0.5],  # outside workspace
        [0.5, 1.01],   # outside workspace
        [0.0, 0.5],    # on the workspace boundary: free
        [0.6, 0.3],    # box corner: closed -> inside
        [0.2, 0.6],    # free
    ])
    expect = [True, False, True, True, True, False, False, True, True, False, True, False]
    assert w.contains_points(pts).tolist() == expect


# ---------------------------------------------------------------------------- states
def _hand_world():
    return World([ConvexPolygon([[0.4, 0.4], [0.6, 0.4], [0.5, 0.6]]), Circle([0.2, 0.8], 0.1)])


def test_state_hand_cases():
    w = _hand_world()
    s = 1e-4  # sigma 0.01, chi2-radius 0.0215
    r = math.sqrt(CHI2 * s)
    cases = [
        ((0.1, 0.1), (s, 0, s), True),
        ((0.5, 0.45), (s, 0, s), False),  # centre inside the triangle
        ((0.5, 0.4 - r * 1.001), (s, 0, s), True),  # just below the base
        ((0.5, 0.4 - r * 0.999), (s, 0, s), False),
        ((0.3 + r * 1.001, 0.8), (s, 0, s), True),  # right of the circle
        ((0.3 + r * 0.999, 0.8), (s, 0, s), False),
        ((r * 0.999, 0.5), (s, 0, s), False),  # leaves the workspace
        ((r * 1.001, 0.5), (s, 0, s), True),
        ((0.1, 0.1), (s, 2 * s, s), False),  # not SPD
        ((0.1, 0.1), (np.nan, 0, s), False),
    ]
    for x, p, exp in cases:
        assert w.ellipse_valid(x, p, CHI2) is exp, (x, p)
        assert bool(w.ellipses_valid([x], [p], CHI2)[0]) is exp, (x, p)
        if np.all(np.isfinite(p)) and p[0] * p[2] > p[1] ** 2:  # the oracle needs SPD input
            assert oracle.state_valid(w, x, p, CHI2) is exp, (x, p)
        if np.all(np.isfinite(p)):
            assert w.ellipse_valid_fcl(x, p, CHI2) is exp, (x, p)


def _random_beliefs(rng, n, lo=1e-6, hi=1e-2):
    return rng.uniform(0, 1, (n, 2)), oracle.random_cov(rng, n, lo, hi)


def test_states_numpy_vs_scalar_vs_fcl_vs_oracle():
    rng = np.random.default_rng(11)
    n_total = 0
    dis_fcl = dis_or = dis_sc = 0
    for scene in range(4):
        w = oracle.random_scene(rng, 5, 2)
        X, P = _random_beliefs(rng, 3000)
        a = w.ellipses_valid(X, P, CHI2)
        o = ~oracle.ellipses_collide(w, X, P, CHI2)
        f = np.array([w.ellipse_valid_fcl(X[i], P[i], CHI2) for i in range(len(X))])
        sc = np.array([w.ellipse_valid(tuple(X[i]), tuple(P[i]), CHI2) for i in range(len(X))])
        n_total += len(X)
        dis_or += int((a != o).sum())
        dis_fcl += int((a != f).sum())
        dis_sc += int((a != sc).sum())
    print(f"\nstates: {n_total} random beliefs; numpy vs oracle {dis_or}, vs FCL {dis_fcl}, vs scalar {dis_sc}")
    assert n_total >= 10_000
    assert dis_sc == 0
    assert dis_or == 0
    assert dis_fcl <= n_total * 1e-4


def _tangent_scales(w, X, P):
    """Per belief, the covariance scale at which the ellipse touches the scene (bisection on
    the oracle, relative accuracy 1e-9)."""
    lo = np.full(len(X), 1e-6)
    hi = np.full(len(X), 1e3)
    for _ in range(70):
        mid = np.sqrt(lo * hi)
        bad = oracle.ellipses_collide(w, X, P * mid[:, None], CHI2)
        hi = np.where(bad, mid, hi)
        lo = np.where(bad, lo, mid)
    return np.sqrt(lo * hi)


def test_states_near_tangency_agreement():
    """Beliefs scaled to within a relative band of tangency: numpy is exact outside a 1e-7
    band; FCL (GJK) agrees outside a 1e-3 band (measured disagreements are printed)."""
    rng = np.random.default_rng(5)
    w = oracle.random_scene(rng, 5, 2)
    X, P = _random_beliefs(rng, 1500)
    keep = w.contains_points(X) == False  # noqa: E712
    X, P = X[keep], P[keep]
    s = _tangent_scales(w, X, P)
    inner = (s > 1e-5) & (s < 1e2)  # drop beliefs whose tangent scale hit the bisection bracket
    X, P, s = X[inner], P[inner], s[inner]
    report = []
    for band in (1e-2, 1e-3, 1e-5, 1e-7):
        for sign in (-1.0, 1.0):
            Ps = P * (s * (1.0 + sign * band))[:, None]
            exp = sign < 0  # smaller than tangent -> valid
            a = w.ellipses_valid(X, Ps, CHI2)
            f = np.array([w.ellipse_valid_fcl(X[i], Ps[i], CHI2) for i in range(len(X))])
            report.append((band, sign, int((a != exp).sum()), int((f != exp).sum())))
            if band >= 1e-7:
                assert (a == exp).all(), (band, sign)
            if band >= 1e-3:
                assert (f == exp).all(), (band, sign)
    print(f"\nnear tangency (n={len(X)}): (band, side, numpy wrong, FCL wrong) {report}")


def test_clearance_signs_and_circle_exact():
    rng = np.random.default_rng(2)
    w = oracle.random_scene(rng, 5, 2)
    X, P = _random_beliefs(rng, 2000)
    v = w.ellipses_valid(X, P, CHI2)
    c = np.array([w.clearance(X[i], P[i], CHI2) for i in range(len(X))])
    assert np.all((c > 0) <= v) and np.all(v <= (c >= 0))
    # circle on the major axis of an axis-aligned ellipse: gap = |dx| - A - r
    wc = World([Circle([0.7, 0.5], 0.1)], lo=(-5, -5), hi=(5, 5))
    A = math.sqrt(CHI2 * 4e-3)
    g = wc.clearance((0.3, 0.5), (4e-3, 0.0, 1e-4), CHI2)
    assert g == pytest.approx(0.4 - A - 0.1, abs=1e-12)
    # a polygon clearance is a lower bound on the Euclidean gap
    wb = World([box([0.6, 0.0], [0.9, 1.0])], lo=(-5, -5), hi=(5, 5))
    g = wb.clearance((0.3, 0.5), (1e-3, 0.0, 1e-3), CHI2)
    assert g == pytest.approx(0.3 - math.sqrt(CHI2 * 1e-3), abs=1e-12)


def test_candidate_obstacles_is_aabb_overlap():
    rng = np.random.default_rng(3)
    w = oracle.random_scene(rng, 5, 3)
    lo_o = np.array([o.aabb[0] for o in w.obstacles])
    hi_o = np.array([o.aabb[1] for o in w.obstacles])
    for _ in range(300):
        a = rng.uniform(0, 1, 2)
        b = a + rng.uniform(0, 0.3, 2)
        got = set(w.candidate_obstacles(a, b))
        exact = set(np.nonzero(np.all(lo_o <= b, 1) & np.all(hi_o >= a, 1))[0].tolist())
        assert exact <= got
        # FCL AABBs of prisms/cylinders are (nearly) the 2-D AABBs
        assert got <= set(np.nonzero(np.all(lo_o <= b + 1e-6, 1) & np.all(hi_o >= a - 1e-6, 1))[0].tolist())


def test_fcl_manager_built_once():
    w = _hand_world()
    assert w._fcl_manager.size() == 2


# ---------------------------------------------------------------------------- swept edges
def test_direction_awareness():
    # a wall to the right; growing covariance hits it only when the edge ends next to it
    w = World([box([0.62, 0.0], [1.0, 1.0])])
    x_far, x_near = (0.2, 0.5), (0.55, 0.5)
    p = (1e-5, 0.0, 1e-5)
    W = (1e-2, 0.0, 1e-2)
    # at x_near the arrival prior p + 0.35 W has sigma_x = 0.06 -> radius 0.127 > 0.07 gap
    assert w.ellipse_valid(x_near, p, CHI2) and w.ellipse_valid(x_far, p, CHI2)
    fwd = w.motions_valid([x_far], [p], [x_near], W, CHI2)[0]
    bwd = w.motions_valid([x_near], [p], [x_far], W, CHI2)[0]
    assert not fwd and bwd
    assert oracle.edges_collide(w, [x_far], [p], [x_near], W, CHI2, step=1e-3)[0]
    assert not oracle.edges_collide(w, [x_near], [p], [x_far], W, CHI2, step=1e-3)[0]
    # batch path agrees with the scalar path
    X0 = np.array([x_far, x_near, x_far])
    X1 = np.array([x_near, x_far, x_far])
    P0 = np.array([p, p, p])
    assert w.motions_valid(X0, P0, X1, W, CHI2).tolist() == [False, True, True]


def _edges(rng, w, n, p_lo=1e-6, p_hi=1e-2, max_len=0.3):
    """Random edges, half of them starting close to an obstacle and heading towards it."""
    X0 = rng.uniform(0, 1, (n, 2))
    h = n // 2
    obs = w.obstacles
    for i in range(h):
        o = obs[rng.integers(len(obs))]
        if isinstance(o, ConvexPolygon):
            k = len(o.vertices)
            j = rng.integers(k)
            t = rng.uniform()
            target = o.vertices[j] * (1 - t) + o.vertices[(j + 1) % k] * t
        else:
            ang = rng.uniform(0, 2 * np.pi)
            target = o.center + o.radius * np.array([np.cos(ang), np.sin(ang)])
        X0[i] = target + rng.normal(0, 0.06, 2)
    L = rng.uniform(0.0, max_len, n)
    th = rng.uniform(0, 2 * np.pi, n)
    X1 = X0 + L[:, None] * np.stack([np.cos(th), np.sin(th)], 1)
    P0 = oracle.random_cov(rng, n, p_lo, p_hi)
    ok = w.ellipses_valid(X0, P0, CHI2)
    return X0[ok], P0[ok], X1[ok]


def _edge_stats(seed, n_scenes, n_per, step, W):
    rng = np.random.default_rng(seed)
    tot = fa = fr = oacc = 0
    for _ in range(n_scenes):
        w = oracle.random_scene(rng, 5, 2)
        X0, P0, X1 = _edges(rng, w, n_per)
        v = w.motions_valid(X0, P0, X1, W, CHI2)
        o = ~oracle.edges_collide(w, X0, P0, X1, W, CHI2, step=step)
        # the scalar path gives the same answers
        idx = rng.choice(len(X0), size=min(60, len(X0)), replace=False)
        for i in idx:
            assert w.motion_valid(X0[i], P0[i], X1[i], W, CHI2) == v[i]
        tot += len(v)
        fa += int((v & ~o).sum())
        fr += int((~v & o).sum())
        oacc += int(o.sum())
    return tot, fa, fr, oacc


@pytest.mark.parametrize("W", [W_LIT, W_BIG], ids=["W=1e-3I", "W=big"])
def test_motions_vs_oracle(W):
    tot, fa, fr, oacc = _edge_stats(7, 10, 1600, 2e-3, W)
    print(f"\nedges {tot} (oracle step 2e-3): false accepts {fa}, false rejects {fr} "
          f"({fr / max(oacc, 1):.4%} of the {oacc} oracle-valid edges)")
    assert tot >= 5000
    assert fa == 0
    assert fr <= 0.02 * oacc


@pytest.mark.slow
@pytest.mark.parametrize("W", [W_LIT, W_BIG], ids=["W=1e-3I", "W=big"])
def test_motions_vs_oracle_dense(W):
    tot, fa, fr, oacc = _edge_stats(8, 20, 1600, 1e-4, W)
    print(f"\nedges {tot} (oracle step 1e-4): false accepts {fa}, false rejects {fr} "
          f"({fr / max(oacc, 1):.4%} of the {oacc} oracle-valid edges)")
    assert tot >= 10_000
    assert fa == 0
    assert fr <= 0.02 * oacc


def test_motions_bad_inputs_and_restrict():
    w = _hand_world()
    X0 = np.array([[0.1, 0.1], [0.1, 0.1], [np.nan, 0.1], [0.1, 0.1]])
    X1 = np.array([[0.3, 0.1], [0.7, 0.5], [0.3, 0.1], [0.3, 0.1]])
    P0 = np.array([[1e-4, 0, 1e-4], [1e-4, 0, 1e-4], [1e-4, 0, 1e-4], [1e-4, 2e-4, 1e-4]])
    assert w.motions_valid(X0, P0, X1, W_LIT, CHI2).tolist() == [True, False, False, False]
    # restricting to the circle only: the edge through the triangle is no longer rejected
    assert w.motions_valid(X0[:2], P0[:2], X1[:2], W_LIT, CHI2, obstacles=[1]).tolist() == [True, True]
    assert w.motion_valid(X0[1], P0[1], X1[1], W_LIT, CHI2, obstacles=[1])
    assert not w.motion_valid(X0[1], P0[1], X1[1], W_LIT, CHI2, obstacles=[0])
    # zero-length edge = the state itself with P0
    assert w.motions_valid(X0[:1], P0[:1], X0[:1], W_LIT, CHI2)[0]
