"""Reading datasets: plain example records, on-the-fly rendering, splits.

Splits
------
Splits are explicit: each ``generate`` call writes one subset named ``<split>/<family>`` (the
split is part of every scene's seed derivation, so splits never share scenes). Selecting
``split="train"`` returns the examples of every subset with that split name (optionally one
``family``), ordered by subset key and then by scene index, which is deterministic. The issue's
layout is ``train/literature`` (>= 5,000), ``val/literature`` (held-out loss for early
stopping), ``test/literature`` (100) and ``test/circle`` (100).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from types import SimpleNamespace
from typing import List, Optional, Sequence, Tuple

import numpy as np

from ..belief import chi2_quantile
from ..learning.encoding import CHANNELS, GRID_DEFAULT, encode_problem, label_tube
from .format import DatasetError, problem_from_record, read_manifest, read_shard, unpack_shard

__all__ = ["Example", "load_records", "load_examples", "render_record", "list_splits"]


@dataclass
class Example:
    """One labelled scene as plain data (for evaluation).

    Attributes
    ----------
    split, family : str
    index : int
        Scene index inside its subset.
    problem : Problem
        The validated problem (exactly the one that was planned).
    means : ndarray of shape (k, 2)
        RI-RRT* solution waypoint means (float32 precision, as stored).
    covs : ndarray of shape (k, 3)
        Packed waypoint covariances ``(P11, P12, P22)``.
    cost, length : float
        Planner cost (``length + alpha * info_gain``) and path length.
    info_gain : float
        Total information gain, nats.
    plan_time : float
        Planner wall time, s.
    num_nodes : int
    planner : str
    node_budget : int or None
    time_limit : float
    scene_seed, plan_seed : int
    first_solution_time : float or None
    """

    split: str
    family: str
    index: int
    problem: object
    means: np.ndarray
    covs: np.ndarray
    cost: float
    length: float
    info_gain: float
    plan_time: float
    num_nodes: int
    planner: str
    node_budget: Optional[int]
    time_limit: float
    scene_seed: int
    plan_seed: int
    first_solution_time: Optional[float] = None


def list_splits(root: str) -> dict:
    """``{split: {family: examples}}`` of a dataset (from its manifest)."""
    return read_manifest(root).get("counts", {})


def load_records(root: str, split: Optional[str] = None, family: Optional[str] = None,
                 verify: bool = True) -> List[dict]:
    """All stored example records of ``split`` (and ``family``), deterministically ordered.

    Records are :func:`~ompl_belief.dataset.format.unpack_shard` dicts plus ``split``. With
    ``verify`` every shard is checked against the SHA-256 in the manifest first.

    Raises
    ------
    DatasetError
        No subset matches (the message lists the available ones), or a shard is corrupt
        (:class:`~ompl_belief.dataset.format.CorruptShardError`, naming the file).
    """
    manifest = read_manifest(root)
    subsets = manifest.get("subsets", {})
    keys = sorted(k for k, e in subsets.items()
                  if (split is None or e["split"] == split) and (family is None or e["family"] == family))
    if not keys:
        available = sorted(subsets)
        raise DatasetError(
            f"no subset with split={split!r} family={family!r} in {root}; available: {available}"
        )
    out: List[dict] = []
    for key in keys:
        entry = subsets[key]
        for sh in sorted(entry["shards"], key=lambda s: s["start"]):
            path = os.path.join(root, sh["file"])
            arrays = read_shard(path, sh["sha256"] if verify else None)
            for rec in unpack_shard(arrays):
                rec["split"] = entry["split"]
                out.append(rec)
    return out


def load_examples(root: str, split: Optional[str] = None, family: Optional[str] = None,
                  verify: bool = True) -> List[Example]:
    """Stored examples as :class:`Example` records with validated ``Problem`` objects.

    Parameters
    ----------
    root : str
        Dataset directory.
    split, family : str, optional
        Filters (``None``: all).
    verify : bool
        Check every shard's SHA-256 against the manifest.
    """
    out = []
    for r in load_records(root, split, family, verify):
        out.append(Example(
            split=r["split"], family=r["family"], index=r["index"],
            problem=problem_from_record(r["scene"]), means=r["means"], covs=r["covs"],
            cost=r["cost"], length=r["length"], info_gain=r["info_gain"],
            plan_time=r["plan_time"], num_nodes=r["num_nodes"], planner=r["planner"],
            node_budget=r["node_budget"], time_limit=r["time_limit"],
            scene_seed=r["scene_seed"], plan_seed=r["plan_seed"],
            first_solution_time=r["first_solution_time"],
        ))
    return out


def _light_problem(scene: dict):
    """What :func:`encode_problem` reads, without re-running the Problem validation."""
    from ..obstacles import Circle, ConvexPolygon
    from ..world import World

    obstacles = [Circle(V[0], r) if kind == 1 else ConvexPolygon(V) for kind, r, V in scene["obstacles"]]
    return SimpleNamespace(
        world=World(obstacles, lo=scene["world_lo"], hi=scene["world_hi"]),
        start_mean=scene["start_mean"],
        target=SimpleNamespace(lo=scene["target_lo"], hi=scene["target_hi"]),
        alpha=scene["alpha"],
    )


def render_record(rec: dict, shape: Sequence[int] = GRID_DEFAULT,
                  label_min_radius: float = 0.0, channels=CHANNELS) -> Tuple[np.ndarray, np.ndarray]:
    """Render one record: input ``(C, N1, N2)`` float32 (O, T, I [, A]) and label ``(N1, N2)``
    float32.

    The grid spans the scene's workspace box; axis 0 is x (see
    :mod:`ompl_belief.learning.encoding`); ``channels`` as in
    :func:`~ompl_belief.learning.encoding.encode_problem`.
    """
    scene = rec["scene"]
    problem = _light_problem(scene)
    x = encode_problem(problem, shape, channels=channels)
    chi2 = chi2_quantile(scene["confidence"])
    y = label_tube(rec["means"], rec["covs"], chi2, scene["W"], shape, lo=scene["world_lo"],
                   hi=scene["world_hi"], min_radius=label_min_radius)
    return x, y
