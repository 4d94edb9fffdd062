"""On-disk format ``ompl-belief/dataset@1``: sharded ``.npz`` files plus a JSON manifest.

Layout
------
::

    DIR/
      manifest.json                      # the index (see below), rewritten atomically
      <split>-<family>/shard-00000.npz   # scenes [0, S) of that subset
      <split>-<family>/shard-00001.npz   # scenes [S, 2S) ...

A *subset* is the output of one ``generate`` configuration: a ``split`` name (``train``,
``val``, ``test``, ...), a scene ``family`` (``literature`` or ``circle``), a ``seed`` and the
labelling parameters. Scene ``k`` of a subset always lands in shard ``k // S`` (``S`` =
``shard_size``, 256 by default), whatever the worker count.

Shard file (``.npz``)
---------------------
A standard zip of ``.npy`` arrays (``numpy.load(path)`` reads it, no pickle needed), written
deterministically (fixed member order and timestamps, deflate), so equal content gives equal
bytes. ``n`` examples (solved scenes), ``m`` obstacles, ``v`` obstacle vertices and ``w`` path
waypoints in total; ``f`` failures. ``*_offsets`` arrays are CSR offsets: example ``e`` owns rows
``offsets[e]:offsets[e + 1]`` of the table they index.

==========================  ===========  =========  ==================================================
key                         shape        dtype      meaning
==========================  ===========  =========  ==================================================
``meta``                    ()           unicode    JSON: format, subset, split, family, shard, start,
                                                    stop, params_digest, encoding_version
``index``                   (n,)         int64      scene index ``k`` inside the subset
``scene_seed``              (n,)         uint32     seed passed to the scene generator
``plan_seed``               (n,)         uint32     seed passed to ``planning.plan``
``name``                    (n,)         unicode    problem name
``family``                  (n,)         unicode    scene family
``planner``                 (n,)         unicode    planner name (``ri-rrtstar``)
``node_budget``             (n,)         int64      planner node budget (-1: none)
``time_limit``              (n,)         float64    planner time limit, s
``world_lo``, ``world_hi``  (n, 2)       float64    workspace box
``obstacle_offsets``        (n + 1,)     int64      -> obstacle table rows
``obstacle_kind``           (m,)         int8       0 = convex polygon, 1 = circle
``obstacle_radius``         (m,)         float64    circle radius (NaN for polygons)
``vertex_offsets``          (m + 1,)     int64      -> ``vertices`` rows (circle: 1 row = centre)
``vertices``                (v, 2)       float32    polygon vertices (CCW) / circle centres (+)
``start_mean``              (n, 2)       float64    ``x_0``
``start_cov``               (n, 3)       float64    ``P_0`` packed ``(P11, P12, P22)``
``target_lo``/``target_hi`` (n, 2)       float64    target box
``target_max_cov_eig``      (n,)         float64    covariance bound of the target (NaN: none)
``alpha``                   (n,)         float64    information weight, cost per **nat**
``W``                       (n, 3)       float64    process noise per unit distance, packed
``confidence``              (n,)         float64    confidence level of the chi^2 ellipses
``path_offsets``            (n + 1,)     int64      -> ``means``/``covs`` rows
``means``                   (w, 2)       float32    solution waypoint means
``covs``                    (w, 3)       float32    solution waypoint covariances, packed
``cost``                    (n,)         float64    path cost ``length + alpha * info_gain``
``length``                  (n,)         float64    path length
``info_gain``               (n,)         float64    total information gain, nats
``num_nodes``               (n,)         int64      planner nodes at the end
``plan_time``               (n,)         float64    wall time of the solve, s (*)
``first_solution_time``     (n,)         float64    s, NaN if none (*)
``failed_index``            (f,)         int64      scene indices the planner did not solve
``failed_reason``           (f,)         unicode    why (``not solved``, ``error: ...``)
==========================  ===========  =========  ==================================================

(+) The generator rounds these coordinates to float32 *before* planning
(:func:`ompl_belief.dataset.generate.round_geometry`), so the stored scene is exactly the
planned one. The path (``means``, ``covs``) is the planner's float64 path rounded to float32
(relative error below 6e-8); ``cost``, ``length`` and ``info_gain`` are the planner's float64
values.

(*) Wall-clock fields (:data:`TIMING_KEYS`) are the only ones that differ between two runs with
the same seed; :func:`content_digest` hashes every other array, so it is equal for reproduced
shards, and the manifest records it next to the file's SHA-256.

Manifest (``manifest.json``)
----------------------------
JSON, sorted keys, rewritten atomically after every finished shard::

    format     "ompl-belief/dataset@1"
    generator  {package, version, encoding_version, ompl, numpy, python}
    counts     {split: {family: examples}}
    subsets    {"<split>/<family>": {
                  split, family, seed, shard_size, n_scenes,
                  params         {split, family, seed, shard_size, planner, node_budget,
                                  time_limit, alpha (null = generator default), n_triangles,
                                  circle_radius, labeller, seed_derivation},
                  params_digest  sha256 of the canonical JSON of params,
                  shards         [{file, start, stop, examples, failures, sha256,
                                   content_sha256, bytes}],
                  failures       [{index, reason}],
                  summary        {scenes, examples, failures, failure_rate, failure_reasons,
                                  time_limited, cost/length/info_gain_nats/waypoints/
                                  plan_time_s: {mean, std, min, median, max},
                                  plan_time_total_s, bytes, wall_time_s, ...},
                  wall_time_total_s  generation wall time summed over all runs}}

Readers check ``format`` and every shard's ``sha256`` before use.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from typing import Dict, Iterable, List, Optional

import numpy as np

from .._io import atomic_write_bytes

__all__ = [
    "FORMAT",
    "MANIFEST",
    "TIMING_KEYS",
    "SHARD_KEYS",
    "DatasetError",
    "CorruptShardError",
    "atomic_write_bytes",
    "sha256_file",
    "npz_bytes",
    "read_shard",
    "content_digest",
    "read_manifest",
    "write_manifest",
    "pack_examples",
    "unpack_shard",
    "scene_record",
    "problem_from_record",
]

FORMAT = "ompl-belief/dataset@1"
MANIFEST = "manifest.json"
TIMING_KEYS = ("plan_time", "first_solution_time")
_STR = "<U"

SHARD_KEYS = (
    "meta", "index", "scene_seed", "plan_seed", "name", "family", "planner", "node_budget",
    "time_limit", "world_lo", "world_hi", "obstacle_offsets", "obstacle_kind", "obstacle_radius",
    "vertex_offsets", "vertices", "start_mean", "start_cov", "target_lo", "target_hi",
    "target_max_cov_eig", "alpha", "W", "confidence", "path_offsets", "means", "covs", "cost",
    "length", "info_gain", "num_nodes", "plan_time", "first_solution_time", "failed_index",
    "failed_reason",
)

_REGEN = "delete it and rerun `ompl-belief dataset generate` with the same arguments to regenerate it"


class DatasetError(ValueError):
    """A dataset directory is missing, inconsistent or was made with other parameters."""


class CorruptShardError(DatasetError):
    """A shard or manifest file is truncated, corrupt or does not match its recorded hash."""


# ---------------------------------------------------------------------------- files


def sha256_file(path: str) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def npz_bytes(arrays: Dict[str, np.ndarray]) -> bytes:
    """Serialise arrays as a deterministic ``.npz`` (deflate, fixed timestamps, given order)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for key, arr in arrays.items():
            member = io.BytesIO()
            arr = np.asarray(arr)
            if not arr.flags.c_contiguous:
                arr = arr.copy(order="C")  # (np.ascontiguousarray would turn 0-d into 1-d)
            np.lib.format.write_array(member, arr, allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue(), compress_type=zipfile.ZIP_DEFLATED, compresslevel=9)
    return buf.getvalue()


def read_shard(path: str, expected_sha256: Optional[str] = None) -> Dict[str, np.ndarray]:
    """Load and validate one shard.

    Raises
    ------
    CorruptShardError
        When the file is unreadable, truncated, misses keys, has inconsistent offsets, or its
        SHA-256 differs from ``expected_sha256``; the message names the file and the fix.
    """
    if not os.path.exists(path):
        raise CorruptShardError(f"shard {path} is missing; rerun `ompl-belief dataset generate` "
                                "with the same arguments to regenerate it")
    if expected_sha256 is not None:
        actual = sha256_file(path)
        if actual != expected_sha256:
            raise CorruptShardError(
                f"shard {path} does not match the SHA-256 recorded in the manifest "
                f"(expected {expected_sha256[:16]}..., got {actual[:16]}...): the file is "
                f"corrupt, truncated or was replaced; {_REGEN}"
            )
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # zipfile.BadZipFile, ValueError, EOFError, OSError, zlib.error
        raise CorruptShardError(
            f"shard {path} is corrupt or truncated ({type(exc).__name__}: {exc}); {_REGEN}"
        ) from None
    missing = [k for k in SHARD_KEYS if k not in arrays]
    if missing:
        raise CorruptShardError(f"shard {path} lacks arrays {missing}; {_REGEN}")
    try:
        meta = json.loads(str(arrays["meta"]))
    except ValueError:
        raise CorruptShardError(f"shard {path} has an unreadable meta record; {_REGEN}") from None
    if meta.get("format") != FORMAT:
        raise DatasetError(
            f"shard {path} has format {meta.get('format')!r}, this version reads {FORMAT!r}; "
            "regenerate the dataset with this version or install the version that wrote it"
        )
    _check_consistency(path, arrays)
    return arrays


def _check_consistency(path: str, a: Dict[str, np.ndarray]) -> None:
    n = a["index"].shape[0]
    problems = []

    def check_offsets(name, rows, length):
        off = a[name]
        if off.shape != (length + 1,) or (length >= 0 and off.size and off[0] != 0):
            problems.append(f"{name} has shape {off.shape}")
            return
        if np.any(np.diff(off) < 0) or off[-1] != rows:
            problems.append(f"{name} does not cover its table ({off[-1]} != {rows})")

    check_offsets("obstacle_offsets", a["obstacle_kind"].shape[0], n)
    check_offsets("vertex_offsets", a["vertices"].shape[0], a["obstacle_kind"].shape[0])
    check_offsets("path_offsets", a["means"].shape[0], n)
    for key in ("scene_seed", "plan_seed", "cost", "length", "info_gain", "alpha", "confidence",
                "plan_time", "num_nodes", "start_mean", "start_cov", "W", "target_lo"):
        if a[key].shape[0] != n:
            problems.append(f"{key} has {a[key].shape[0]} rows for {n} examples")
    if a["covs"].shape != (a["means"].shape[0], 3):
        problems.append("covs does not match means")
    if problems:
        raise CorruptShardError(f"shard {path} is inconsistent ({'; '.join(problems)}); {_REGEN}")


def content_digest(arrays: Dict[str, np.ndarray]) -> str:
    """SHA-256 over every array except the wall-clock :data:`TIMING_KEYS` (dtype, shape, bytes).

    Two generations with the same seed and parameters give equal digests.
    """
    h = hashlib.sha256()
    for key in SHARD_KEYS:
        if key in TIMING_KEYS:
            continue
        arr = np.ascontiguousarray(arrays[key])
        h.update(key.encode())
        h.update(str(arr.dtype.str).encode())
        h.update(repr(arr.shape).encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def read_manifest(root: str) -> dict:
    """Read and check ``root/manifest.json``; clear errors when missing, corrupt or foreign."""
    path = os.path.join(root, MANIFEST)
    if not os.path.isdir(root):
        raise FileNotFoundError(f"dataset directory {root} does not exist")
    if not os.path.exists(path):
        raise FileNotFoundError(
            f"{path} not found: {root} is not a dataset directory (create one with "
            "`ompl-belief dataset generate --out DIR ...`)"
        )
    try:
        with open(path, "r", encoding="utf-8") as fh:
            manifest = json.load(fh)
    except (ValueError, OSError) as exc:
        raise CorruptShardError(
            f"manifest {path} is corrupt or truncated ({exc}); delete it and rerun "
            "`ompl-belief dataset generate` with the same arguments: finished shards are "
            "re-validated and kept"
        ) from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        got = manifest.get("format") if isinstance(manifest, dict) else None
        raise DatasetError(f"manifest {path} has format {got!r}, this version reads {FORMAT!r}")
    return manifest


def write_manifest(root: str, manifest: dict) -> None:
    """Atomically (re)write ``root/manifest.json`` (sorted keys, 1-space indent)."""
    data = json.dumps(manifest, indent=1, sort_keys=True, allow_nan=False).encode("utf-8") + b"\n"
    atomic_write_bytes(os.path.join(root, MANIFEST), data)


# ---------------------------------------------------------------------------- records <-> arrays


def _str_array(values: List[str]) -> np.ndarray:
    width = max([1] + [len(v) for v in values])
    return np.array(values, dtype=f"{_STR}{width}")


def scene_record(problem) -> dict:
    """Plain picklable description of a :class:`~ompl_belief.problem.Problem` (numpy arrays).

    Keys: ``name``, ``world_lo``/``world_hi`` (2,), ``obstacles`` (list of ``(kind, radius,
    vertices (k, 2))``, kind 0 = polygon, 1 = circle with its centre as the single vertex),
    ``start_mean`` (2,), ``start_cov`` (3,) packed, ``target_lo``/``target_hi`` (2,),
    ``target_max_cov_eig`` (float, NaN: none), ``alpha`` (nats), ``W`` (3,) packed,
    ``confidence``.
    """
    obstacles = []
    for o in problem.world.obstacles:
        if hasattr(o, "radius"):
            obstacles.append((1, float(o.radius), np.asarray(o.center, np.float64).reshape(1, 2)))
        else:
            obstacles.append((0, float("nan"), np.asarray(o.vertices, np.float64).reshape(-1, 2)))
    tmax = problem.target.max_cov_eig
    S = np.asarray(problem.start_cov, np.float64)
    W = np.asarray(problem.W, np.float64)
    return {
        "name": str(problem.name),
        "world_lo": np.asarray(problem.world.lo, np.float64).copy(),
        "world_hi": np.asarray(problem.world.hi, np.float64).copy(),
        "obstacles": obstacles,
        "start_mean": np.asarray(problem.start_mean, np.float64).copy(),
        "start_cov": np.array([S[0, 0], S[0, 1], S[1, 1]]),
        "target_lo": np.asarray(problem.target.lo, np.float64).copy(),
        "target_hi": np.asarray(problem.target.hi, np.float64).copy(),
        "target_max_cov_eig": float("nan") if tmax is None else float(tmax),
        "alpha": float(problem.alpha),
        "W": np.array([W[0, 0], W[0, 1], W[1, 1]]),
        "confidence": float(problem.confidence),
    }


def problem_from_record(rec: dict):
    """Rebuild the (validated) :class:`~ompl_belief.problem.Problem` of a scene record."""
    from ..problem import Problem, TargetBox
    from ..obstacles import Circle, ConvexPolygon
    from ..world import World

    obstacles = []
    for kind, radius, V in rec["obstacles"]:
        if kind == 1:
            obstacles.append(Circle(V[0], radius))
        else:
            obstacles.append(ConvexPolygon(V))
    s, w = rec["start_cov"], rec["W"]
    tmax = rec["target_max_cov_eig"]
    return Problem(
        world=World(obstacles, lo=rec["world_lo"], hi=rec["world_hi"]),
        start_mean=rec["start_mean"],
        start_cov=np.array([[s[0], s[1]], [s[1], s[2]]]),
        target=TargetBox(rec["target_lo"], rec["target_hi"],
                         None if np.isnan(tmax) else float(tmax)),
        alpha=rec["alpha"],
        W=np.array([[w[0], w[1]], [w[1], w[2]]]),
        confidence=rec["confidence"],
        name=rec["name"],
    )


def _offsets(counts: Iterable[int]) -> np.ndarray:
    counts = np.asarray(list(counts), dtype=np.int64)
    return np.concatenate([np.zeros(1, np.int64), np.cumsum(counts)])


def pack_examples(meta: dict, examples: List[dict], failures: List[dict]) -> Dict[str, np.ndarray]:
    """Turn labelled records (see :mod:`ompl_belief.dataset.generate`) into shard arrays.

    ``examples`` are sorted by ``index``; each holds ``problem`` (``Problem.to_dict()``),
    ``means`` (k, 2), ``covs`` (k, 3) and the scalar results. Returns arrays in
    :data:`SHARD_KEYS` order.
    """
    examples = sorted(examples, key=lambda e: e["index"])
    failures = sorted(failures, key=lambda f: f["index"])
    n = len(examples)
    obs_count, kinds, radii, verts, path_counts = [], [], [], [], []
    for ex in examples:
        obstacles = ex["scene"]["obstacles"]
        obs_count.append(len(obstacles))
        for kind, radius, V in obstacles:
            kinds.append(kind)
            radii.append(radius)
            verts.append(np.asarray(V, np.float64).reshape(-1, 2))
        path_counts.append(len(ex["means"]))

    def col(fn, dtype, shape=()):
        if n == 0:
            return np.zeros((0,) + shape, dtype=dtype)
        return np.array([fn(ex) for ex in examples], dtype=dtype).reshape((n,) + shape)

    def sc(key):
        return lambda e: e["scene"][key]

    def opt_float(v):
        return np.nan if v is None else float(v)

    def stack(key, width):
        if n == 0:
            return np.zeros((0, width), np.float32)
        return np.concatenate(
            [np.asarray(e[key], np.float64).reshape(-1, width) for e in examples]
        ).astype(np.float32)

    arrays = {
        "meta": np.array(json.dumps(meta, sort_keys=True)),
        "index": col(lambda e: e["index"], np.int64),
        "scene_seed": col(lambda e: e["scene_seed"], np.uint32),
        "plan_seed": col(lambda e: e["plan_seed"], np.uint32),
        "name": _str_array([e["scene"]["name"] for e in examples]),
        "family": _str_array([e["family"] for e in examples]),
        "planner": _str_array([e["planner"] for e in examples]),
        "node_budget": col(lambda e: -1 if e["node_budget"] is None else e["node_budget"], np.int64),
        "time_limit": col(lambda e: e["time_limit"], np.float64),
        "world_lo": col(sc("world_lo"), np.float64, (2,)),
        "world_hi": col(sc("world_hi"), np.float64, (2,)),
        "obstacle_offsets": _offsets(obs_count),
        "obstacle_kind": np.asarray(kinds, dtype=np.int8),
        "obstacle_radius": np.asarray(radii, dtype=np.float64),
        "vertex_offsets": _offsets(len(v) for v in verts),
        "vertices": (np.concatenate(verts, axis=0) if verts else np.zeros((0, 2))).astype(np.float32),
        "start_mean": col(sc("start_mean"), np.float64, (2,)),
        "start_cov": col(sc("start_cov"), np.float64, (3,)),
        "target_lo": col(sc("target_lo"), np.float64, (2,)),
        "target_hi": col(sc("target_hi"), np.float64, (2,)),
        "target_max_cov_eig": col(sc("target_max_cov_eig"), np.float64),
        "alpha": col(sc("alpha"), np.float64),
        "W": col(sc("W"), np.float64, (3,)),
        "confidence": col(sc("confidence"), np.float64),
        "path_offsets": _offsets(path_counts),
        "means": stack("means", 2),
        "covs": stack("covs", 3),
        "cost": col(lambda e: e["cost"], np.float64),
        "length": col(lambda e: e["length"], np.float64),
        "info_gain": col(lambda e: e["info_gain"], np.float64),
        "num_nodes": col(lambda e: e["num_nodes"], np.int64),
        "plan_time": col(lambda e: e["plan_time"], np.float64),
        "first_solution_time": col(lambda e: opt_float(e.get("first_solution_time")), np.float64),
        "failed_index": np.asarray([f["index"] for f in failures], dtype=np.int64),
        "failed_reason": _str_array([f["reason"] for f in failures]),
    }
    assert tuple(arrays) == SHARD_KEYS
    return arrays


def _opt(v: float):
    v = float(v)
    return None if np.isnan(v) else v


def unpack_shard(a: Dict[str, np.ndarray]) -> List[dict]:
    """Inverse of :func:`pack_examples` (without the failures): one plain record per example.

    Each record holds ``scene`` (a :func:`scene_record`; rebuild the problem with
    :func:`problem_from_record`), ``means`` (k, 2) and ``covs`` (k, 3) as float64 arrays, and
    the scalars ``index``, ``scene_seed``, ``plan_seed``, ``family``, ``planner``,
    ``node_budget``, ``time_limit`` (s), ``cost``, ``length``, ``info_gain`` (nats),
    ``num_nodes``, ``plan_time`` (s), ``first_solution_time`` (s or None).
    """
    out = []
    oo, vo, po = a["obstacle_offsets"], a["vertex_offsets"], a["path_offsets"]
    for e in range(a["index"].shape[0]):
        obstacles = []
        for o in range(oo[e], oo[e + 1]):
            obstacles.append((int(a["obstacle_kind"][o]), float(a["obstacle_radius"][o]),
                              a["vertices"][vo[o]:vo[o + 1]].astype(np.float64)))
        scene = {
            "name": str(a["name"][e]),
            "world_lo": a["world_lo"][e].copy(),
            "world_hi": a["world_hi"][e].copy(),
            "obstacles": obstacles,
            "start_mean": a["start_mean"][e].copy(),
            "start_cov": a["start_cov"][e].copy(),
            "target_lo": a["target_lo"][e].copy(),
            "target_hi": a["target_hi"][e].copy(),
            "target_max_cov_eig": float(a["target_max_cov_eig"][e]),
            "alpha": float(a["alpha"][e]),
            "W": a["W"][e].copy(),
            "confidence": float(a["confidence"][e]),
        }
        nb = int(a["node_budget"][e])
        out.append({
            "index": int(a["index"][e]),
            "scene_seed": int(a["scene_seed"][e]),
            "plan_seed": int(a["plan_seed"][e]),
            "family": str(a["family"][e]),
            "planner": str(a["planner"][e]),
            "node_budget": None if nb < 0 else nb,
            "time_limit": float(a["time_limit"][e]),
            "scene": scene,
            "means": a["means"][po[e]:po[e + 1]].astype(np.float64),
            "covs": a["covs"][po[e]:po[e + 1]].astype(np.float64),
            "cost": float(a["cost"][e]),
            "length": float(a["length"][e]),
            "info_gain": float(a["info_gain"][e]),
            "num_nodes": int(a["num_nodes"][e]),
            "plan_time": float(a["plan_time"][e]),
            "first_solution_time": _opt(a["first_solution_time"][e]),
        })
    return out
