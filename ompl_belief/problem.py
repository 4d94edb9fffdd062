"""Belief-space planning problems: the target box, the validated :class:`Problem` and its file
format (the scene generators are in :mod:`ompl_belief.scenes`).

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
from typing import Any, Dict, Iterable, Mapping, Optional, Tuple

import numpy as np
import yaml

from .belief import alpha_from_bits, check_covariance, check_vector2, chi2_quantile, pack
from .world import World

__all__ = [
    "FORMAT",
    "TargetBox",
    "Problem",
    "load_problem",
    "save_problem",
]

#: Version tag written to and required in every problem file.
FORMAT = "ompl-belief/problem@1"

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
