"""Belief-space planning problems: the target box, the validated :class:`Problem`, its file
format and the scene generators.

Units and conventions
---------------------
Positions are in workspace units (``[0, 1]^2`` in the literature scenes), covariances in units
squared, ``W`` in units squared per unit distance travelled, and the information weight
``alpha`` in **cost units per nat** (natural log). Weights quoted in bits (the ACC 2021 paper)
convert with :func:`ompl_belief.belief.alpha_from_bits` (``alpha_nats = alpha_bits / ln 2``).
A belief is in the target when its chi^2 confidence ellipse lies inside the target box.

File format ``ompl-belief/problem@1``
-------------------------------------
A problem file is YAML (``.yaml`` / ``.yml``) or JSON (``.json``), chosen by the file suffix,
holding one mapping::

    format: ompl-belief/problem@1      # required, exactly this string
    name: my-scene                     # optional, default ""
    workspace: {lo: [0, 0], hi: [1, 1]}    # required; axis-aligned bounds, lo < hi
    obstacles:                         # optional, default []; convex obstacles
      - {type: polygon, vertices: [[0.2, 0.2], [0.4, 0.2], [0.3, 0.4]]}
      - {type: circle, center: [0.6, 0.6], radius: 0.1}
      - {type: box, lo: [0.7, 0.1], hi: [0.8, 0.3]}   # read as a polygon (written back as one)
      # type: triangle (vertices) is accepted as an alias of polygon
    start:                             # required
      mean: [0.1, 0.1]                 # start position
      cov: [[1.0e-9, 0.0], [0.0, 1.0e-9]]  # 2x2 SPD, a packed [P11, P12, P22] or a scalar s (s I)
    target:                            # required; axis-aligned box inside the workspace
      lo: [0.85, 0.85]
      hi: [0.95, 0.95]
      max_cov_eig: 1.0e-4              # optional bound on the largest eigenvalue of P
    alpha: 0.4328                      # information weight in cost units per nat, >= 0 ...
    # alpha_bits: 0.3                  # ... OR per bit (converted to nats); never both
    W: 1.0e-3                          # process noise per unit distance: 2x2 SPD or scalar w (w I)
    confidence: 0.9                    # chi^2 confidence level in (0, 1); 0.9 -> chi^2 = 4.605

Rules: unknown keys are errors (they are usually typos) and name the key; missing required
keys name the key; every error raised by :func:`load_problem` starts with the file path and
the key path, e.g. ``problem.yaml: start.cov: start.cov is not positive definite ...``.
Numbers written as ``1e-3`` (which YAML 1.1 reads as a string) are accepted. ``to_dict``
writes ``alpha`` in nats, ``W`` as a scalar when it is a multiple of the identity, and only
plain Python floats and lists, so ``save``/``load_problem`` round trips are exact.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import numbers
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterable, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import yaml

from .belief import alpha_from_bits, check_covariance, check_vector2, chi2_quantile, pack
from .world import Circle, ConvexPolygon, World, box

__all__ = [
    "FORMAT",
    "TargetBox",
    "Problem",
    "load_problem",
    "save_problem",
    "literature_scene",
    "circle_variant",
    "default_problem",
    "narrow_passage_problem",
    "narrow_passage_bounds",
]

#: Version tag written to and required in every problem file.
FORMAT = "ompl-belief/problem@1"

SeedLike = Union[int, np.random.Generator, None]

# ----------------------------------------------------------------------------- helpers


def _number(value, name: str) -> float:
    """A finite float; strings such as ``"1e-3"`` (YAML 1.1 reads them as strings) are parsed."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ValueError(f"{name} must be a number, got the string {value!r}") from None
    if not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {out!r}")
    return out


def _spd_or_scalar(value, name: str) -> np.ndarray:
    """A 2x2 SPD matrix from a matrix, a packed triple or a positive scalar ``s`` (``s I``)."""
    arr = np.asarray(value, dtype=float) if not isinstance(value, str) else None
    if arr is None or arr.ndim == 0:
        s = _number(value if arr is None else arr.item(), name)
        if not s > 0.0:
            raise ValueError(
                f"{name} must be positive definite; the scalar {s!r} means {s!r} * I and must be > 0"
            )
        return s * np.eye(2)
    return check_covariance(arr, name=name)


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=float)
    arr.setflags(write=False)
    return arr


def _plain(obj):
    """Recursively convert numpy scalars/arrays and tuples to plain Python lists and floats."""
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj)
    return obj


def _rng(seed: SeedLike) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool):
        raise ValueError(f"seed must be an int or a numpy Generator, got {seed!r}")
    return np.random.default_rng(seed)


# ----------------------------------------------------------------------------- target box


class TargetBox:
    """Axis-aligned target box in the workspace.

    A belief ``(x, P)`` is in the target when its chi^2 confidence ellipse lies inside the box
    and, if ``max_cov_eig`` is set, the largest eigenvalue of ``P`` is at most ``max_cov_eig``.
    The ellipse test is exact: the ellipse's bounding half-widths are ``sqrt(chi2 P11)`` and
    ``sqrt(chi2 P22)``, and an ellipse lies inside an axis-aligned box iff its bounding box does.

    Parameters
    ----------
    lo, hi : (2,) array_like
        Lower-left and upper-right corners (workspace units), ``lo < hi`` componentwise.
    max_cov_eig : float, optional
        Upper bound on the largest covariance eigenvalue (units squared), ``> 0``.
    """

    __slots__ = ("_lo", "_hi", "_max_cov_eig")

    def __init__(self, lo, hi, max_cov_eig: Optional[float] = None):
        lo = check_vector2(lo, "target lo")
        hi = check_vector2(hi, "target hi")
        if not np.all(lo < hi):
            raise ValueError(
                f"target box needs lo < hi in both coordinates, got lo={lo.tolist()} "
                f"hi={hi.tolist()}; swap or widen the corners"
            )
        if max_cov_eig is not None:
            max_cov_eig = _number(max_cov_eig, "target max_cov_eig")
            if not max_cov_eig > 0.0:
                raise ValueError(
                    f"target max_cov_eig must be > 0 (units squared) or omitted, got {max_cov_eig!r}"
                )
        self._lo = _readonly(lo)
        self._hi = _readonly(hi)
        self._max_cov_eig = max_cov_eig

    @property
    def lo(self) -> np.ndarray:
        """(2,) lower-left corner."""
        return self._lo

    @property
    def hi(self) -> np.ndarray:
        """(2,) upper-right corner."""
        return self._hi

    @property
    def max_cov_eig(self) -> Optional[float]:
        """Bound on the largest covariance eigenvalue, or ``None``."""
        return self._max_cov_eig

    @property
    def center(self) -> np.ndarray:
        """(2,) centre of the box."""
        return 0.5 * (self._lo + self._hi)

    @property
    def size(self) -> np.ndarray:
        """(2,) side lengths."""
        return self._hi - self._lo

    def fit_variance(self, chi2: float) -> float:
        """Largest isotropic variance ``p`` (units squared) such that ``(box centre, p I)`` is
        in the target: ``(min half side)^2 / chi2``, capped by ``max_cov_eig``."""
        half = 0.5 * float(np.min(self.size))
        p = half * half / float(chi2)
        if self._max_cov_eig is not None:
            p = min(p, self._max_cov_eig)
        return p

    def contains_belief(self, x, p3, chi2: float) -> bool:
        """Whether the belief ``(x, P)`` is in the target.

        Parameters
        ----------
        x : (2,) array_like
            Mean position.
        p3 : (3,) array_like or (2, 2)
            Covariance, packed ``(P11, P12, P22)`` or as a matrix.
        chi2 : float
            Chi-square level of the confidence ellipse.
        """
        try:
            a, b, c = (float(v) for v in p3)
        except (TypeError, ValueError):
            m = np.asarray(p3, dtype=float)
            if m.shape != (2, 2):
                raise ValueError(f"p3 must be packed (P11, P12, P22) or 2x2, got shape {m.shape}")
            a, b, c = float(m[0, 0]), 0.5 * float(m[0, 1] + m[1, 0]), float(m[1, 1])
        if not (a > 0.0 and c > 0.0 and a * c - b * b > 0.0):
            return False
        x0, x1 = float(x[0]), float(x[1])
        hx = math.sqrt(chi2 * a)
        hy = math.sqrt(chi2 * c)
        lo, hi = self._lo, self._hi
        if not (x0 - hx >= lo[0] and x0 + hx <= hi[0] and x1 - hy >= lo[1] and x1 + hy <= hi[1]):
            return False
        if self._max_cov_eig is not None:
            lam = 0.5 * (a + c) + math.sqrt((0.5 * (a - c)) ** 2 + b * b)
            if lam > self._max_cov_eig:
                return False
        return True

    def contains_beliefs(self, X, P3, chi2: float) -> np.ndarray:
        """Vectorised :meth:`contains_belief`.

        Parameters
        ----------
        X : (n, 2) array_like
            Means.
        P3 : (n, 3) array_like
            Packed covariances ``(P11, P12, P22)``.
        chi2 : float
            Chi-square level.

        Returns
        -------
        (n,) bool array; non-positive-definite or NaN covariances give ``False``.
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        P3 = np.atleast_2d(np.asarray(P3, dtype=float))
        a, b, c = P3[:, 0], P3[:, 1], P3[:, 2]
        with np.errstate(invalid="ignore"):
            spd = (a > 0.0) & (c > 0.0) & (a * c - b * b > 0.0)
            hx = np.sqrt(chi2 * np.where(spd, a, 0.0))
            hy = np.sqrt(chi2 * np.where(spd, c, 0.0))
            lo, hi = self._lo, self._hi
            ok = (
                spd
                & (X[:, 0] - hx >= lo[0])
                & (X[:, 0] + hx <= hi[0])
                & (X[:, 1] - hy >= lo[1])
                & (X[:, 1] + hy <= hi[1])
            )
            if self._max_cov_eig is not None:
                lam = 0.5 * (a + c) + np.sqrt((0.5 * (a - c)) ** 2 + b * b)
                ok &= lam <= self._max_cov_eig
        return ok

    def distance(self, x) -> float:
        """Euclidean distance (workspace units) from the point ``x`` (2,) to the box; 0 inside."""
        x = np.asarray(x, dtype=float)
        gap = np.maximum(np.maximum(self._lo - x, x - self._hi), 0.0)
        return float(math.hypot(gap[0], gap[1]))

    def to_dict(self) -> Dict[str, Any]:
        """``{"lo": [..], "hi": [..]}`` plus ``"max_cov_eig"`` when set (plain Python types)."""
        d: Dict[str, Any] = {"lo": _plain(self._lo), "hi": _plain(self._hi)}
        if self._max_cov_eig is not None:
            d["max_cov_eig"] = float(self._max_cov_eig)
        return d

    def __eq__(self, other) -> bool:
        if not isinstance(other, TargetBox):
            return NotImplemented
        return (
            np.array_equal(self._lo, other._lo)
            and np.array_equal(self._hi, other._hi)
            and self._max_cov_eig == other._max_cov_eig
        )

    def __hash__(self) -> int:
        return hash((tuple(self._lo), tuple(self._hi), self._max_cov_eig))

    def __repr__(self) -> str:
        extra = "" if self._max_cov_eig is None else f", max_cov_eig={self._max_cov_eig!r}"
        return f"TargetBox(lo={self._lo.tolist()}, hi={self._hi.tolist()}{extra})"


# ----------------------------------------------------------------------------- problem

_REACH_GRID = 21  # points per side of the grid probing the target box for free space


@dataclass(frozen=True, eq=False)
class Problem:
    """A validated minimum-sensing navigation problem.

    Attributes
    ----------
    world : World
        Obstacles and workspace bounds (the boundary counts as an obstacle).
    start_mean : (2,) ndarray
        Start position (workspace units).
    start_cov : (2, 2) ndarray
        Start covariance (units squared), SPD. A positive scalar ``s`` is accepted as ``s I``.
    target : TargetBox
        Target region.
    alpha : float
        Information weight in cost units per **nat**, ``>= 0`` (0: shortest path).
    W : (2, 2) ndarray
        Process noise per unit distance travelled (units squared per unit), SPD; a scalar
        ``w`` is accepted as ``w I``.
    confidence : float
        Confidence level of the chi^2 ellipses, in ``(0, 1)``.
    name : str
        Free-form label.

    Raises
    ------
    ValueError
        On construction, naming the offending field and the fix: non-SPD/asymmetric/NaN
        covariances, a start whose confidence ellipse collides with an obstacle or the
        boundary, a target box outside the workspace or fully covered by obstacles, a
        negative/NaN ``alpha`` or a confidence outside ``(0, 1)``.
    """

    world: World
    start_mean: np.ndarray
    start_cov: np.ndarray
    target: TargetBox
    alpha: float
    W: np.ndarray
    confidence: float
    name: str = ""

    def __post_init__(self):
        world = self.world
        for attr in ("ellipse_valid", "ellipses_valid", "contains_points", "lo", "hi", "to_dict"):
            if not hasattr(world, attr):
                raise TypeError(f"world must be an ompl_belief.world.World, got {type(world)!r}")
        if not isinstance(self.target, TargetBox):
            raise TypeError(f"target must be a TargetBox, got {type(self.target)!r}")
        if not isinstance(self.name, str):
            raise ValueError(f"name must be a string, got {self.name!r}")
        set_ = object.__setattr__
        set_(self, "start_mean", _readonly(check_vector2(self.start_mean, "start_mean")))
        set_(self, "start_cov", _readonly(_spd_or_scalar(self.start_cov, "start_cov")))
        alpha = _number(self.alpha, "alpha")
        if not alpha >= 0.0:
            raise ValueError(
                f"alpha must be a finite number >= 0 (cost units per nat; 0 = shortest path), "
                f"got {self.alpha!r}; convert a weight in bits with alpha_from_bits"
            )
        set_(self, "alpha", float(alpha))
        set_(self, "W", _readonly(_spd_or_scalar(self.W, "W")))
        if isinstance(self.confidence, bool) or not isinstance(
            self.confidence, (numbers.Real, np.floating)
        ):
            raise ValueError(f"confidence must be a number in (0, 1), got {self.confidence!r}")
        conf = float(self.confidence)
        if not (0.0 < conf < 1.0):
            raise ValueError(
                f"confidence must lie strictly between 0 and 1 (e.g. 0.9), got {self.confidence!r}"
            )
        set_(self, "confidence", conf)
        self._check_geometry()

    def _check_geometry(self) -> None:
        world, target, chi2 = self.world, self.target, self.chi2
        wlo = np.asarray(world.lo, dtype=float)
        whi = np.asarray(world.hi, dtype=float)
        if np.any(target.lo < wlo) or np.any(target.hi > whi):
            raise ValueError(
                f"target box lo={target.lo.tolist()} hi={target.hi.tolist()} is not inside the "
                f"workspace lo={wlo.tolist()} hi={whi.tolist()}; move or shrink the target"
            )
        x = self.start_mean
        if bool(np.asarray(world.contains_points(x[None, :]))[0]):
            raise ValueError(
                f"start_mean {x.tolist()} lies inside an obstacle or outside the workspace: "
                "start collides with obstacle/boundary; move the start or shrink start_cov"
            )
        if not world.ellipse_valid(x, pack(self.start_cov), chi2):
            major = math.sqrt(chi2 * float(np.linalg.eigvalsh(self.start_cov)[-1]))
            raise ValueError(
                f"start confidence ellipse (mean {x.tolist()}, chi2={chi2:.4g}, semi-major axis "
                f"{major:.4g}) collides with obstacle/boundary; move the start or shrink start_cov"
            )
        u = (np.arange(_REACH_GRID) + 0.5) / _REACH_GRID
        gx, gy = np.meshgrid(
            target.lo[0] + u * target.size[0], target.lo[1] + u * target.size[1], indexing="ij"
        )
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
        if np.all(np.asarray(world.contains_points(pts), dtype=bool)):
            raise ValueError(
                f"target box lo={target.lo.tolist()} hi={target.hi.tolist()} is unreachable: "
                f"obstacles cover every point of a {_REACH_GRID}x{_REACH_GRID} grid inside it, "
                "so no belief fits; move the target or the obstacles"
            )

    # -- derived quantities -------------------------------------------------------------
    @property
    def chi2(self) -> float:
        """Chi-square quantile of ``confidence`` for d = 2 (0.9 -> 4.605)."""
        return chi2_quantile(self.confidence, 2)

    @property
    def W3(self) -> Tuple[float, float, float]:
        """``W`` packed as a float triple ``(W11, W12, W22)``."""
        return tuple(float(v) for v in pack(self.W))

    @property
    def start_cov3(self) -> np.ndarray:
        """(3,) packed start covariance."""
        return pack(self.start_cov)

    def replace(self, **changes) -> "Problem":
        """A validated copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    # -- (de)serialisation --------------------------------------------------------------
    def to_dict(self) -> Dict[str, Any]:
        """The problem as plain Python data in the ``ompl-belief/problem@1`` format."""
        wd = self.world.to_dict()
        W = self.W
        if W[0, 1] == 0.0 and W[0, 0] == W[1, 1]:
            w_out: Any = float(W[0, 0])
        else:
            w_out = _plain(W)
        return {
            "format": FORMAT,
            "name": self.name,
            "workspace": {"lo": _plain(wd["bounds"]["lo"]), "hi": _plain(wd["bounds"]["hi"])},
            "obstacles": _plain(wd.get("obstacles", [])),
            "start": {"mean": _plain(self.start_mean), "cov": _plain(self.start_cov)},
            "target": self.target.to_dict(),
            "alpha": float(self.alpha),
            "W": w_out,
            "confidence": float(self.confidence),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Problem":
        """Build a problem from ``ompl-belief/problem@1`` data (see the module docstring).

        Raises ``ValueError`` whose message starts with the key path (``start.cov: ...``).
        """
        return _problem_from_dict(d)

    def save(self, path) -> Path:
        """Write the problem to ``path`` (YAML for ``.yaml``/``.yml``, JSON for ``.json``)."""
        return save_problem(self, path)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Problem):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # mutable-looking numpy fields; compare with ==

    def __repr__(self) -> str:
        n = len(getattr(self.world, "obstacles", ()))
        return (
            f"Problem(name={self.name!r}, obstacles={n}, start_mean={self.start_mean.tolist()}, "
            f"target={self.target!r}, alpha={self.alpha!r}, confidence={self.confidence!r})"
        )


# ----------------------------------------------------------------------------- file format

_TOP_REQUIRED = ("format", "workspace", "start", "target", "W", "confidence")
_TOP_OPTIONAL = ("name", "obstacles", "alpha", "alpha_bits")
_OBSTACLE_KEYS = {
    "polygon": {"type", "vertices"},
    "triangle": {"type", "vertices"},
    "circle": {"type", "center", "radius"},
    "box": {"type", "lo", "hi"},
}


def _check_keys(d, where: str, required: Iterable[str], optional: Iterable[str] = ()) -> None:
    label = f"{where}: " if where else ""
    if not isinstance(d, Mapping):
        raise ValueError(f"{label}expected a mapping, got {type(d).__name__} {d!r}")
    required = list(required)
    allowed = set(required) | set(optional)
    for key in d:
        if key not in allowed:
            hint = difflib.get_close_matches(str(key), sorted(allowed), n=1)
            did = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ValueError(
                f"{label}unknown key {key!r}{did}; allowed keys: {', '.join(sorted(allowed))}"
            )
    for key in required:
        if key not in d:
            raise ValueError(f"{label}missing required key {key!r}")


def _wrap(where: str, fn, *args):
    try:
        return fn(*args)
    except ValueError as exc:
        msg = str(exc)
        raise ValueError(msg if msg.startswith(f"{where}:") else f"{where}: {msg}") from None


def _problem_from_dict(d: Mapping[str, Any]) -> Problem:
    _check_keys(d, "", _TOP_REQUIRED, _TOP_OPTIONAL)
    if d["format"] != FORMAT:
        raise ValueError(f"format: expected {FORMAT!r}, got {d['format']!r}")
    name = d.get("name", "")
    if name is None:
        name = ""
    if not isinstance(name, str):
        raise ValueError(f"name: must be a string, got {name!r}")

    ws = d["workspace"]
    _check_keys(ws, "workspace", ("lo", "hi"))
    wlo = check_vector2(ws["lo"], "workspace.lo")
    whi = check_vector2(ws["hi"], "workspace.hi")
    if not np.all(wlo < whi):
        raise ValueError(f"workspace: needs lo < hi, got lo={wlo.tolist()} hi={whi.tolist()}")
    obstacles = d.get("obstacles", None)
    if obstacles is None:
        obstacles = []
    if not isinstance(obstacles, (list, tuple)):
        raise ValueError(f"obstacles: expected a list, got {type(obstacles).__name__}")
    for i, ob in enumerate(obstacles):
        where = f"obstacles[{i}]"
        if not isinstance(ob, Mapping):
            raise ValueError(f"{where}: expected a mapping, got {ob!r}")
        kind = ob.get("type")
        if kind not in _OBSTACLE_KEYS:
            raise ValueError(
                f"{where}.type: must be one of {sorted(_OBSTACLE_KEYS)}, got {kind!r}"
            )
        _check_keys(ob, f"{where} ({kind})", sorted(_OBSTACLE_KEYS[kind]))
    try:
        world = World.from_dict(
            {"bounds": {"lo": wlo.tolist(), "hi": whi.tolist()}, "obstacles": _plain(obstacles)}
        )
    except (ValueError, TypeError, KeyError) as exc:
        raise ValueError(f"obstacles: {exc}") from None

    st = d["start"]
    _check_keys(st, "start", ("mean", "cov"))
    mean = _wrap("start.mean", check_vector2, st["mean"], "start.mean")
    cov = _wrap("start.cov", _spd_or_scalar, st["cov"], "start.cov")

    tg = d["target"]
    _check_keys(tg, "target", ("lo", "hi"), ("max_cov_eig",))
    target = _wrap("target", TargetBox, tg["lo"], tg["hi"], tg.get("max_cov_eig"))

    has_a, has_b = "alpha" in d, "alpha_bits" in d
    if has_a and has_b:
        raise ValueError(
            "alpha/alpha_bits: give either alpha (cost per nat) or alpha_bits (cost per bit), "
            "not both"
        )
    if not (has_a or has_b):
        raise ValueError("missing required key 'alpha' (cost per nat) or 'alpha_bits' (per bit)")
    if has_a:
        alpha = _number(d["alpha"], "alpha")
        key = "alpha"
    else:
        alpha_bits = _number(d["alpha_bits"], "alpha_bits")
        key = "alpha_bits"
        if not alpha_bits >= 0.0:
            raise ValueError(f"alpha_bits: must be >= 0, got {alpha_bits!r}")
        alpha = alpha_from_bits(alpha_bits)
    if not alpha >= 0.0:
        raise ValueError(f"{key}: must be >= 0 (cost units per {'nat' if has_a else 'bit'}), "
                         f"got {alpha!r}")
    W = _wrap("W", _spd_or_scalar, d["W"], "W")
    confidence = _number(d["confidence"], "confidence")
    if not (0.0 < confidence < 1.0):
        raise ValueError(f"confidence: must lie strictly between 0 and 1, got {confidence!r}")
    return Problem(
        world=world,
        start_mean=mean,
        start_cov=cov,
        target=target,
        alpha=alpha,
        W=W,
        confidence=confidence,
        name=name,
    )


def _suffix_kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return "yaml"
    if suffix == ".json":
        return "json"
    raise ValueError(
        f"{path}: unknown problem file suffix {path.suffix!r}; use .yaml, .yml or .json"
    )


def save_problem(problem: Problem, path) -> Path:
    """Write ``problem`` to ``path`` as YAML or JSON (by suffix); returns the path."""
    path = Path(path)
    kind = _suffix_kind(path)
    data = problem.to_dict()
    if kind == "yaml":
        text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    else:
        text = json.dumps(data, indent=2) + "\n"
    path.write_text(text)
    return path


def load_problem(path) -> Problem:
    """Read a problem file (YAML or JSON by suffix). Every ``ValueError`` names the file path.

    Raises
    ------
    FileNotFoundError
        When the file does not exist.
    ValueError
        ``"<path>: <key path>: <what is wrong and how to fix it>"``.
    """
    path = Path(path)
    kind = _suffix_kind(path)
    text = path.read_text()
    try:
        data = yaml.safe_load(text) if kind == "yaml" else json.loads(text)
    except (yaml.YAMLError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not valid {kind.upper()}: {exc}") from None
    try:
        return Problem.from_dict(data)
    except (ValueError, TypeError, KeyError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        raise ValueError(f"{path}: {msg}") from None


# ----------------------------------------------------------------------------- geometry helpers


def _polygon_box_overlap(vertices: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Separating-axis test: does the convex polygon (k, 2) overlap the box [lo, hi]?"""
    v = np.asarray(vertices, dtype=float)
    if v[:, 0].max() < lo[0] or v[:, 0].min() > hi[0]:
        return False
    if v[:, 1].max() < lo[1] or v[:, 1].min() > hi[1]:
        return False
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    edges = np.roll(v, -1, axis=0) - v
    for e in edges:
        n = np.array([-e[1], e[0]])
        pv = v @ n
        pc = corners @ n
        if pv.max() < pc.min() or pc.max() < pv.min():
            return False
    return True


def _random_triangle(rng: np.random.Generator, radius_range, lo, hi, keep_out) -> ConvexPolygon:
    """One non-degenerate CCW triangle: centroid ~ U([lo+0.1, hi-0.1]), vertices at random
    angles and radii ~ U(radius_range) around it, not overlapping ``keep_out`` boxes."""
    span = hi - lo
    for _ in range(10_000):
        c = lo + span * rng.uniform(0.1, 0.9, size=2)
        ang = np.sort(rng.uniform(0.0, 2.0 * math.pi, size=3))
        rad = rng.uniform(radius_range[0], radius_range[1], size=3)
        v = c + rad[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        e = np.roll(v, -1, axis=0) - v
        area2 = e[0, 0] * e[1, 1] - e[0, 1] * e[1, 0]
        if area2 < 0.0:
            v = v[::-1]
            area2 = -area2
        area = 0.5 * area2
        # Shape quality 4 sqrt(3) A / sum |e|^2: 1 for equilateral, 0 for degenerate.
        quality = 4.0 * math.sqrt(3.0) * area / float(np.sum(e * e))
        if quality < 0.4 or area < 1e-3 * float(span[0] * span[1]):
            continue
        if any(_polygon_box_overlap(v, klo, khi) for klo, khi in keep_out):
            continue
        return ConvexPolygon(v)
    raise RuntimeError("could not draw a valid triangle; relax radius_range or the keep-out boxes")


def _grid_connected(world, start, target: TargetBox, clearance: float, n: int = 65) -> bool:
    """Whether ``start`` reaches ``target`` on an n x n grid of points whose clearance disk
    (radius ``clearance``) is free, moving between 4-neighbours."""
    lo = np.asarray(world.lo, dtype=float)
    hi = np.asarray(world.hi, dtype=float)
    gx = np.linspace(lo[0], hi[0], n)
    gy = np.linspace(lo[1], hi[1], n)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel()], axis=1)
    chi2 = chi2_quantile(0.9)
    p = clearance * clearance / chi2
    P3 = np.broadcast_to(np.array([p, 0.0, p]), (pts.shape[0], 3))
    free = np.asarray(world.ellipses_valid(pts, np.ascontiguousarray(P3), chi2), bool).reshape(n, n)
    goal = free & target.contains_beliefs(pts, P3, chi2).reshape(n, n)
    if not goal.any():
        return False
    d2 = np.sum((pts - np.asarray(start, dtype=float)) ** 2, axis=1).reshape(n, n)
    d2 = np.where(free, d2, np.inf)
    i = int(np.argmin(d2))
    if not np.isfinite(d2.flat[i]) or d2.flat[i] > (2.0 * (hi - lo).max() / (n - 1)) ** 2:
        return False
    reach = np.zeros((n, n), dtype=bool)
    reach.flat[i] = True
    while True:
        grown = reach.copy()
        grown[1:, :] |= reach[:-1, :]
        grown[:-1, :] |= reach[1:, :]
        grown[:, 1:] |= reach[:, :-1]
        grown[:, :-1] |= reach[:, 1:]
        grown &= free
        if (grown & goal).any():
            return True
        if np.array_equal(grown, reach):
            return False
        reach = grown


# ----------------------------------------------------------------------------- generators

_LIT_TARGET = ((0.85, 0.85), (0.95, 0.95))


def literature_scene(
    seed: SeedLike,
    n_triangles: int = 5,
    alpha: float = alpha_from_bits(0.3),
    *,
    target_lo: Sequence[float] = _LIT_TARGET[0],
    target_hi: Sequence[float] = _LIT_TARGET[1],
    radius_range: Tuple[float, float] = (0.05, 0.2),
    W: float = 1e-3,
    start_cov: float = 1e-9,
    confidence: float = 0.9,
    min_start_distance: float = 0.3,
    start_clearance: float = 0.02,
    target_margin: float = 0.02,
    ensure_connected: bool = True,
    max_attempts: int = 1000,
    name: Optional[str] = None,
) -> Problem:
    """A random scene as in Taus et al.: ``[0, 1]^2``, random triangles, fixed target, random start.

    Bit-for-bit reproducible: the same ``seed`` gives the same problem.

    Parameters
    ----------
    seed : int or numpy.random.Generator
        Seed (or generator, which is advanced).
    n_triangles : int
        Number of triangles. Each has its centroid ~ U([0.1, 0.9]^2) and three vertices at
        uniformly random angles and radii ~ U(``radius_range``) around it; degenerate or very
        thin triangles (shape quality ``4 sqrt(3) A / sum |e|^2 < 0.4``) and triangles
        overlapping the target box grown by ``target_margin`` are redrawn.
    alpha : float
        Information weight in cost per nat (default 0.3 bits = 0.4328 nats).
    target_lo, target_hi : (2,) sequence
        Fixed target box (default 0.1 x 0.1 at ``[0.85, 0.95]^2``).
    radius_range : (float, float)
        Vertex radius range (workspace units).
    W : float
        Isotropic process noise per unit distance, ``W = w I`` (default 1e-3).
    start_cov : float
        Isotropic start covariance (default 1e-9, a nearly exact start).
    confidence : float
        Confidence level (0.9 -> chi^2 = 4.605).
    min_start_distance : float
        Minimum Euclidean distance from the start to the target box.
    start_clearance : float
        Radius of a disk around the start that must be free of obstacles and inside the
        workspace.
    ensure_connected : bool
        Redraw the scene unless the start reaches the target on a 65 x 65 grid of points
        with 0.01 clearance (a cheap solvability filter).
    max_attempts : int
        Scene redraws before giving up with ``RuntimeError``.
    name : str, optional
        Problem name (default ``"literature-<seed>"``).

    Returns
    -------
    Problem
    """
    rng = _rng(seed)
    if name is None:
        name = f"literature-{seed}" if isinstance(seed, (int, np.integer)) else "literature"
    lo = np.zeros(2)
    hi = np.ones(2)
    target = TargetBox(target_lo, target_hi)
    keep_out = [(target.lo - target_margin, target.hi + target_margin)]
    chi2 = chi2_quantile(confidence)
    p_clear = start_clearance * start_clearance / chi2
    p_clear3 = np.array([p_clear, 0.0, p_clear])
    for _ in range(max_attempts):
        tris = [_random_triangle(rng, radius_range, lo, hi, keep_out) for _ in range(n_triangles)]
        world = World(tris, lo=tuple(lo), hi=tuple(hi))
        start = None
        for _ in range(200):
            x = lo + (hi - lo) * rng.uniform(0.0, 1.0, size=2)
            if target.distance(x) < min_start_distance:
                continue
            if world.ellipse_valid(x, p_clear3, chi2):
                start = x
                break
        if start is None:
            continue
        if ensure_connected and not _grid_connected(world, start, target, 0.01):
            continue
        return Problem(
            world=world,
            start_mean=start,
            start_cov=start_cov * np.eye(2),
            target=target,
            alpha=alpha,
            W=W * np.eye(2),
            confidence=confidence,
            name=name,
        )
    raise RuntimeError(f"literature_scene: no valid scene in {max_attempts} attempts")


def circle_variant(
    problem: Problem,
    seed: SeedLike,
    radius: float = 0.1,
    *,
    margin: float = 0.02,
    ensure_connected: bool = True,
    max_attempts: int = 10_000,
) -> Problem:
    """``problem`` plus one circle (the generalisation test of Taus et al.).

    The centre is uniform in the workspace shrunk by ``radius``; it is redrawn while the
    circle comes within ``margin`` of the start confidence ellipse (its semi-major axis) or
    of the target box, or (``ensure_connected``) cuts the start off from the target.

    Parameters
    ----------
    problem : Problem
    seed : int or numpy.random.Generator
    radius : float
        Circle radius (workspace units, default 0.1).
    margin : float
        Minimum gap to the start ellipse and the target box.
    ensure_connected : bool
        Apply the same grid solvability filter as :func:`literature_scene`.
    max_attempts : int
        Redraws before ``RuntimeError``.

    Returns
    -------
    Problem
        Same fields, world with the extra circle, name ``"<name>+circle"``.
    """
    radius = _number(radius, "radius")
    if not radius > 0.0:
        raise ValueError(f"radius must be > 0, got {radius!r}")
    rng = _rng(seed)
    world = problem.world
    lo = np.asarray(world.lo, dtype=float)
    hi = np.asarray(world.hi, dtype=float)
    if np.any(hi - lo <= 2.0 * radius):
        raise ValueError(f"radius {radius!r} does not fit in the workspace")
    major = math.sqrt(problem.chi2 * float(np.linalg.eigvalsh(problem.start_cov)[-1]))
    for _ in range(max_attempts):
        c = lo + radius + (hi - lo - 2.0 * radius) * rng.uniform(0.0, 1.0, size=2)
        if np.hypot(*(c - problem.start_mean)) <= radius + major + margin:
            continue
        if problem.target.distance(c) <= radius + margin:
            continue
        new_world = World(list(world.obstacles) + [Circle(c, radius)], lo=world.lo, hi=world.hi)
        if ensure_connected and not _grid_connected(
            new_world, problem.start_mean, problem.target, 0.01
        ):
            continue
        return dataclasses.replace(problem, world=new_world, name=f"{problem.name}+circle")
    raise RuntimeError(f"circle_variant: no valid circle position in {max_attempts} attempts")


def default_problem() -> Problem:
    """The fixed, hand-made demo problem (used by the ``demo`` command).

    ``[0, 1]^2`` with four triangles and a central box; start ``(0.1, 0.1)`` with covariance
    ``1e-9 I``; target ``[0.85, 0.95]^2``; ``alpha = 0.3`` bits (0.4328 nats), ``W = 1e-3 I``,
    90 % confidence. The diagonal is blocked by the box, so the path has to choose a side, and
    the triangles leave corridors of different widths.
    """
    obstacles = [
        box((0.40, 0.40), (0.60, 0.60)),
        ConvexPolygon([(0.15, 0.32), (0.33, 0.26), (0.26, 0.50)]),
        ConvexPolygon([(0.55, 0.08), (0.80, 0.18), (0.63, 0.30)]),
        ConvexPolygon([(0.72, 0.42), (0.92, 0.52), (0.74, 0.70)]),
        ConvexPolygon([(0.28, 0.74), (0.50, 0.68), (0.44, 0.90)]),
    ]
    return Problem(
        world=World(obstacles, lo=(0.0, 0.0), hi=(1.0, 1.0)),
        start_mean=np.array([0.1, 0.1]),
        start_cov=1e-9 * np.eye(2),
        target=TargetBox((0.85, 0.85), (0.95, 0.95)),
        alpha=alpha_from_bits(0.3),
        W=1e-3 * np.eye(2),
        confidence=0.9,
        name="default",
    )


# ----------------------------------------------------------------------------- narrow passage

_NP_START = (0.1, 0.5)
_NP_TARGET = ((0.85, 0.45), (0.95, 0.55))
_NP_WALL_X = 0.5  # wall centre line


def _narrow_geometry(gap: float, wall_thickness: float, wall_top: float):
    x0 = _NP_WALL_X - 0.5 * wall_thickness
    x1 = _NP_WALL_X + 0.5 * wall_thickness
    lower = ((x0, 0.0), (x1, 0.5 - 0.5 * gap))
    upper = ((x0, 0.5 + 0.5 * gap), (x1, wall_top))
    return x0, x1, lower, upper


def narrow_passage_problem(
    alpha: float = alpha_from_bits(0.3),
    gap: float = 0.035,
    wall_thickness: float = 0.02,
    wall_top: float = 0.63,
) -> Problem:
    """A wall with a narrow gap on the straight route and a wide detour around its top.

    Geometry on ``[0, 1]^2``: start ``x0 = (0.1, 0.5)`` with ``P0 = 1e-9 I``; target box
    ``[0.85, 0.95] x [0.45, 0.55]``; a vertical wall ``x in [0.49, 0.51]`` made of two boxes,
    ``y in [0, 0.4825]`` (touching the bottom boundary) and ``y in [0.5175, 0.63]``, leaving a
    gap of width ``g = 0.035`` at ``y = 0.5``; above the wall a free band ``y in [0.63, 1]``.
    ``W = 1e-3 I``, 90 % confidence, ``chi2 = 4.605``.

    Why ``alpha = 0`` and ``alpha = 0.3`` bits disagree (numbers from
    :func:`narrow_passage_bounds` for the defaults):

    * Without sensing the chi^2 ellipse radius after a distance ``s`` is
      ``sqrt(chi2 * 1e-3 * s) = 0.0679 sqrt(s)``: 0.0424 at the gap entrance (``s = 0.39``),
      more than twice the half gap ``g / 2 = 0.0175``.
    * **Gap route, lower bound.** When the mean is inside the gap, the vertical line through
      it meets both walls at distances ``a + b = g``, so the conditional variance of y given x,
      ``c = 1 / (P^{-1})_22``, must satisfy ``c <= (g/2)^2 / chi2 = 6.65e-5``. Motion adds at
      least ``d w`` to ``c``, and a measurement that takes ``c`` from ``c_prior`` to ``c_post``
      costs at least ``1/2 log(c_prior / c_post)`` nats (chain rule
      ``det P = P11 * c``), so by telescoping any path needs
      ``I_y >= 1/2 log((1e-9 + 0.39e-3) / 6.65e-5) = 0.884`` nats before entering the gap.
      Ending in the target needs ``P11 <= 0.05^2 / chi2 = 5.43e-4`` after at least 0.75 of
      travel: the x-marginal term adds ``I_x >= 1/2 log(0.75e-3 / 5.43e-4) = 0.162`` nats.
      Length ``>= 0.75``, so cost ``>= 0.75 + 0.4328 * 1.046 = 1.203``.
    * **Detour, upper bound.** Fly over the wall with no sensing along
      ``(0.1, 0.5) -> (0.49, 0.68) -> (0.51, 0.685) -> (0.9, 0.5)`` (length 0.882; the
      growing ellipse, radius ``0.0679 sqrt(s)``, clears every wall corner and the boundary)
      and measure once at the target centre down to ``(0.049^2 / chi2) I`` (both axes):
      ``log(0.882e-3 / 5.21e-4) = 0.526`` nats, cost ``0.882 + 0.4328 * 0.526 = 1.109``,
      below the gap route's 1.203 (an 8 % margin). So the optimum with ``alpha = 0.3`` bits
      takes the detour.
    * **alpha = 0.** Information is free, the gap is geometrically open, and the straight
      route (0.75 to the target box) beats the shortest detour around the wall corners
      (0.780, 4 % longer): the optimum goes through the gap. Crossing the 0.02 wall needs
      nodes within about 0.023 of it with a tiny covariance, so RI-RRT* needs on the order
      of 10,000 nodes to find the gap.

    Parameters
    ----------
    alpha : float
        Information weight in cost per nat (default 0.3 bits).
    gap : float
        Gap width (workspace units).
    wall_thickness : float
        Wall thickness along x.
    wall_top : float
        Upper end of the wall; the detour passes above it.

    Returns
    -------
    Problem
        Named ``"narrow-passage"``. Check other parameter choices with
        :func:`narrow_passage_bounds`.
    """
    _, _, lower, upper = _narrow_geometry(gap, wall_thickness, wall_top)
    return Problem(
        world=World([box(*lower), box(*upper)], lo=(0.0, 0.0), hi=(1.0, 1.0)),
        start_mean=np.array(_NP_START),
        start_cov=1e-9 * np.eye(2),
        target=TargetBox(*_NP_TARGET),
        alpha=alpha,
        W=1e-3 * np.eye(2),
        confidence=0.9,
        name="narrow-passage",
    )


def _dist_to_box(pts: np.ndarray, lo, hi) -> np.ndarray:
    gap = np.maximum(np.maximum(np.asarray(lo) - pts, pts - np.asarray(hi)), 0.0)
    return np.hypot(gap[:, 0], gap[:, 1])


def narrow_passage_bounds(
    alpha: float = alpha_from_bits(0.3),
    gap: float = 0.035,
    wall_thickness: float = 0.02,
    wall_top: float = 0.63,
    final_radius: float = 0.049,
    n_samples: int = 400,
) -> Dict[str, Any]:
    """The cost arithmetic behind :func:`narrow_passage_problem` (see its docstring).

    Returns
    -------
    dict
        ``chi2``, ``p_gap`` (largest conditional variance fitting the gap), ``p_target``
        (largest variance fitting the target), ``gap_length_lb`` (0.75), ``gap_info_lb``
        (nats), ``gap_cost_lb``, ``detour_waypoints`` ((4, 2) list), ``detour_length``,
        ``detour_info`` (nats), ``detour_cost_ub`` (a verified feasible no-sensing detour plus
        one final measurement; its growing ellipse is checked against the walls and the
        boundary at ``n_samples`` points), ``shortest_detour_length``
        (geometric, around the wall corners, to the target box) and ``alpha0_gap_wins``
        (``gap_length_lb`` < the geometric detour), ``detour_wins``
        (``detour_cost_ub < gap_cost_lb``: the detour is optimal at this ``alpha``).
    """
    chi2 = chi2_quantile(0.9)
    w = 1e-3
    p0 = 1e-9
    x0, x1, lower, upper = _narrow_geometry(gap, wall_thickness, wall_top)
    start = np.array(_NP_START)
    tlo, thi = (np.array(v) for v in _NP_TARGET)
    tcen = 0.5 * (tlo + thi)
    half_t = 0.5 * float(np.min(thi - tlo))
    p_gap = (0.5 * gap) ** 2 / chi2
    p_target = half_t**2 / chi2
    s_in = x0 - start[0]
    length_lb = tlo[0] - start[0]
    info_y = 0.5 * math.log((p0 + s_in * w) / p_gap)
    info_x = max(0.5 * math.log((p0 + length_lb * w) / p_target), 0.0)
    gap_info = info_y + info_x
    gap_cost = length_lb + alpha * gap_info

    def detour(c1, c2):
        pts = np.array([start, [x0, wall_top + c1], [x1, wall_top + c2], tcen])
        seg = np.hypot(*np.diff(pts, axis=0).T)
        S = np.concatenate([[0.0], np.cumsum(seg)])
        s = np.linspace(0.0, S[-1], n_samples)
        xs = np.stack([np.interp(s, S, pts[:, 0]), np.interp(s, S, pts[:, 1])], axis=1)
        r = np.sqrt(chi2 * (p0 + s * w))
        ok = bool(
            np.all(_dist_to_box(xs, *lower) > r)
            and np.all(_dist_to_box(xs, *upper) > r)
            and np.all(xs - r[:, None] > 0.0)
            and np.all(xs + r[:, None] < 1.0)
        )
        return ok, pts, float(S[-1])

    best = None
    for c1 in np.arange(0.03, 0.15, 0.005):
        for c2 in np.arange(c1, 0.16, 0.005):
            ok, pts, L = detour(c1, c2)
            if ok and (best is None or L < best[1]):
                best = (pts, L)
    if best is None:
        raise RuntimeError("narrow_passage_bounds: no feasible detour found")
    pts, L = best
    p_final = final_radius**2 / chi2
    detour_info = max(math.log((p0 + L * w) / p_final), 0.0)
    detour_cost = L + alpha * detour_info
    corner_a = np.array([x0, wall_top])
    corner_b = np.array([x1, wall_top])
    near_t = np.array([tlo[0], min(max(wall_top, tlo[1]), thi[1])])
    shortest_detour = float(
        np.hypot(*(corner_a - start)) + (x1 - x0) + np.hypot(*(near_t - corner_b))
    )
    return {
        "chi2": chi2,
        "gap": gap,
        "p_gap": p_gap,
        "p_target": p_target,
        "radius_at_gap_no_sensing": math.sqrt(chi2 * (p0 + s_in * w)),
        "gap_length_lb": float(length_lb),
        "gap_info_y_lb": info_y,
        "gap_info_x_lb": info_x,
        "gap_info_lb": gap_info,
        "gap_cost_lb": gap_cost,
        "detour_waypoints": pts.tolist(),
        "detour_length": L,
        "detour_info": detour_info,
        "detour_cost_ub": detour_cost,
        "shortest_detour_length": shortest_detour,
        "alpha0_gap_wins": bool(length_lb < shortest_detour),
        "detour_wins": bool(detour_cost < gap_cost),
    }
