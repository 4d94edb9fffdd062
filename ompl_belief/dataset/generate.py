"""Dataset generation: random scenes labelled by RI-RRT*, sharded, parallel and resumable.

Determinism
-----------
Scene ``k`` of a subset ``(split, family)`` generated with ``seed`` draws all its randomness from
``numpy.random.SeedSequence(entropy=seed, spawn_key=(key(family, split), k))`` (``key`` is the
first 4 bytes of ``sha256("<family>/<split>")``): three 32-bit words give the scene seed, the
planner seed (passed to :func:`ompl_belief.planning.plan`, so RI-RRT*'s own sampling is seeded)
and the circle seed. Nothing depends on the worker count, the executor or the completion order,
and different splits of the same family never share a scene stream. The planner stops at the
node budget (``time_limit`` is only a safety cap: an example that hits it is timing dependent
and is counted as ``time_limited`` in the summary).

Resumability
------------
Scene ``k`` belongs to shard ``k // shard_size``. A shard is written (atomically: temporary
file, fsync, ``os.replace``) once all its scenes are labelled, then the manifest is rewritten
(also atomically) with the shard's SHA-256. A rerun with the same arguments verifies and skips
the finished shards (a shard written just before a kill but missing from the manifest is
validated and adopted), so killing the process never loses a finished shard and never
duplicates work beyond the unfinished shards. Before extending a subset, the first stored
scene of its last finished shard is labelled again and must come out identical: the
parameter digest cannot see a code change, and this keeps one subset from mixing the labels of
two planner versions (a few seconds per resumed run).
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
import multiprocessing as mp
import os
import platform
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Dict, Iterable, Iterator, List, Optional

import numpy as np

from ..learning.encoding import ENCODING_VERSION
from .format import (
    FORMAT,
    MANIFEST,
    CorruptShardError,
    DatasetError,
    atomic_write_bytes,
    content_digest,
    npz_bytes,
    pack_examples,
    read_manifest,
    read_shard,
    scene_record,
    sha256_file,
    unpack_shard,
    write_manifest,
)

__all__ = [
    "FAMILIES",
    "EXECUTORS",
    "DEFAULT_SHARD_SIZE",
    "DEFAULT_NODE_BUDGET",
    "DEFAULT_TIME_LIMIT",
    "DEFAULT_LABELLER",
    "scene_seeds",
    "make_scene",
    "round_geometry",
    "label_scene",
    "generate",
    "subset_key",
    "subset_dir",
]

FAMILIES = ("literature", "circle")
EXECUTORS = ("process", "serial", "ray")
DEFAULT_SHARD_SIZE = 256
DEFAULT_NODE_BUDGET = 6000  # justified by benchmarks/convergence.py (see the data card)
DEFAULT_TIME_LIMIT = 120.0
#: Import path ``module:function`` of the labelling function (``planning.plan``'s signature).
DEFAULT_LABELLER = "ompl_belief.planning:plan"
_LOCK = ".generate.lock"


# ---------------------------------------------------------------------------- seeds and scenes


def _stream_key(family: str, split: str) -> int:
    return int.from_bytes(hashlib.sha256(f"{family}/{split}".encode()).digest()[:4], "little")


def scene_seeds(seed: int, family: str, split: str, k: int) -> Dict[str, int]:
    """Seeds of scene ``k``: ``{"scene_seed", "plan_seed", "circle_seed"}`` (32-bit ints).

    ``plan_seed`` lies in ``[1, 2^31 - 1]`` (OMPL ignores seed 0).
    """
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=(_stream_key(family, split), int(k)))
    w = ss.generate_state(3, dtype=np.uint32)
    return {
        "scene_seed": int(w[0]),
        "plan_seed": int(w[1]) % (2**31 - 1) + 1,
        "circle_seed": int(w[2]),
    }


def scene_alpha(alpha, scene_seed: int) -> Optional[float]:
    """The information weight (per nat) of one scene: ``alpha`` itself, or, for a list of
    weights (a multi-alpha subset), ``alpha[scene_seed % len(alpha)]``; ``None``: the scene
    generator's default."""
    if isinstance(alpha, (list, tuple)):
        return float(alpha[int(scene_seed) % len(alpha)])
    return alpha


def make_scene(family: str, scene_seed: int, circle_seed: int, alpha: Optional[float] = None,
               n_triangles: int = 5, circle_radius: float = 0.1, name: Optional[str] = None):
    """Build the :class:`~ompl_belief.problem.Problem` of one scene.

    ``literature``: :func:`~ompl_belief.scenes.literature_scene` (``n_triangles`` random
    triangles, fixed target box, random start); ``circle``: the same plus a circle of radius
    ``circle_radius`` placed by :func:`~ompl_belief.scenes.circle_variant`. ``alpha`` (cost per
    nat) defaults to the generator's (0.3 bits).
    """
    from ..scenes import circle_variant, literature_scene

    kwargs = {"n_triangles": int(n_triangles)}
    if alpha is not None:
        kwargs["alpha"] = float(alpha)
    if name is not None:
        kwargs["name"] = name
    if family not in FAMILIES:
        raise ValueError(f"unknown family {family!r}; choose one of {FAMILIES}")
    problem = literature_scene(int(scene_seed), **kwargs)
    if family == "circle":
        problem = circle_variant(problem, int(circle_seed), radius=float(circle_radius))
    return round_geometry(problem)


def round_geometry(problem):
    """The problem with obstacle vertices and circle centres rounded to float32 values.

    The shards store those coordinates as float32 (half the bytes of the largest table), so
    the generator plans on the rounded scene and the stored problem is *exactly* the planned
    one (the shift is below 3e-8 workspace units; start, target and radii stay float64).
    """
    from ..obstacles import Circle, ConvexPolygon
    from ..world import World

    def r32(v):
        return np.asarray(v, dtype=np.float64).astype(np.float32).astype(np.float64)

    obstacles = [Circle(r32(o.center), o.radius) if hasattr(o, "radius") else ConvexPolygon(r32(o.vertices))
                 for o in problem.world.obstacles]
    return problem.replace(world=World(obstacles, lo=problem.world.lo, hi=problem.world.hi))


def _resolve(path: str):
    module, _, attr = path.partition(":")
    if not module or not attr:
        raise ValueError(f"labeller must be 'module:function', got {path!r}")
    return getattr(importlib.import_module(module), attr)


def label_scene(task: dict) -> dict:
    """Worker entry point: build one scene from plain seeds and label it with the planner.

    ``task`` is a plain dict (``index``, ``family``, ``split``, seeds, ``params``,
    ``labeller``); OMPL objects are created here, inside the worker, and never leave it.
    Returns an example record (``scene`` = :func:`~ompl_belief.dataset.format.scene_record`,
    ``means``, ``covs``, scalars) or ``{"index", "failed": reason}``.
    """
    p = task["params"]
    k = task["index"]
    name = f"{task['split']}/{task['family']}/{k}"
    try:
        problem = make_scene(task["family"], task["scene_seed"], task["circle_seed"],
                             alpha=scene_alpha(p["alpha"], task["scene_seed"]),
                             n_triangles=p["n_triangles"],
                             circle_radius=p["circle_radius"], name=name)
    except Exception as exc:  # noqa: BLE001 - recorded as a failure, not stored
        return {"index": k, "failed": f"scene error: {type(exc).__name__}: {exc}"}
    from .._ompl import ou

    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_WARN)  # OMPL's per-solve Info lines would flood the progress bar
    try:
        fn = _resolve(task["labeller"])
        res = fn(problem, planner=p["planner"], time_limit=p["time_limit"],
                 seed=task["plan_seed"], max_nodes=p["node_budget"])
    except Exception as exc:  # noqa: BLE001
        return {"index": k, "failed": f"planner error: {type(exc).__name__}: {exc}"}
    finally:
        ou.setLogLevel(level)
    if not res.solved:
        return {"index": k, "failed": "not solved"}
    means = np.asarray(res.means, dtype=np.float64).reshape(-1, 2)
    covs = np.asarray(res.covs, dtype=np.float64).reshape(-1, 3)
    if means.shape[0] < 1 or covs.shape[0] != means.shape[0]:
        return {"index": k, "failed": f"planner error: bad path shapes {means.shape}, {covs.shape}"}
    return {
        "index": k,
        "scene_seed": task["scene_seed"],
        "plan_seed": task["plan_seed"],
        "family": task["family"],
        "planner": str(p["planner"]),
        "node_budget": p["node_budget"],
        "time_limit": float(p["time_limit"]),
        "scene": scene_record(problem),
        "means": means,
        "covs": covs,
        "cost": float(res.cost),
        "length": float(res.length),
        "info_gain": float(res.info_gain),
        "num_nodes": int(res.num_nodes),
        "plan_time": float(res.time),
        "first_solution_time": res.first_solution_time,
    }


# ---------------------------------------------------------------------------- executors


def _watch_parent(parent_pid: int) -> None:  # pragma: no cover - runs in worker processes
    while True:
        time.sleep(1.0)
        if os.getppid() != parent_pid:
            os._exit(1)


def _worker_init(parent_pid: int) -> None:  # pragma: no cover - runs in worker processes
    """Process-pool initialiser: exit when the parent dies (e.g. ``kill -9`` on generate)."""
    import ompl_belief  # noqa: F401  (the OMPL import fix before anything else)

    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()


def _run_serial(tasks: Iterable[dict], workers: int, address) -> Iterator[dict]:
    for task in tasks:
        yield label_scene(task)


def _run_process(tasks: Iterable[dict], workers: int, address) -> Iterator[dict]:
    ctx = mp.get_context("spawn")
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                             initargs=(os.getpid(),))
    window = 4 * workers
    pending = set()
    ok = False
    try:
        for task in tasks:
            while len(pending) >= window:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    yield f.result()
            pending.add(ex.submit(label_scene, task))
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                yield f.result()
        ok = True
    finally:
        if ok:
            ex.shutdown(wait=True)
        else:  # interrupted or failed: do not wait for running scenes
            for f in pending:
                f.cancel()
            procs = list(getattr(ex, "_processes", {}).values())
            ex.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                if p.is_alive():
                    p.terminate()


def _import_ray():
    try:
        import ray  # noqa: F401
    except ImportError:
        raise ImportError(
            "executor='ray' needs the optional dependency ray: pip install 'ompl-belief[ray]' "
            "(or pip install ray)"
        ) from None
    return ray


def _run_ray(tasks: Iterable[dict], workers: int, address) -> Iterator[dict]:
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        kwargs = {"ignore_reinit_error": True, "include_dashboard": False, "log_to_driver": False}
        if address:
            kwargs["address"] = address
        else:
            kwargs["num_cpus"] = workers
        ray.init(**kwargs)
        started = True
    remote = ray.remote(num_cpus=1, max_retries=0)(label_scene)
    window = 4 * max(workers, int(ray.cluster_resources().get("CPU", workers)))
    pending: List = []
    ok = False
    try:
        for task in tasks:
            while len(pending) >= window:
                done, pending = ray.wait(pending, num_returns=1)
                for r in ray.get(done):
                    yield r
            pending.append(remote.remote(task))
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for r in ray.get(done):
                yield r
        ok = True
    finally:
        if not ok:
            for ref in pending:
                ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


_EXECUTORS = {"serial": _run_serial, "process": _run_process, "ray": _run_ray}


# ---------------------------------------------------------------------------- bookkeeping


def subset_key(split: str, family: str) -> str:
    """Manifest key of a subset: ``"<split>/<family>"``."""
    return f"{split}/{family}"


def subset_dir(split: str, family: str) -> str:
    """Directory (relative to the dataset root) holding a subset's shards."""
    return f"{split}-{family}"


def _params_digest(params: dict) -> str:
    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()


def _generator_info() -> dict:
    from importlib import metadata

    from .. import __version__

    def version(name):
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return None

    return {
        "package": "ompl-belief",
        "version": __version__,
        "encoding_version": ENCODING_VERSION,
        "ompl": version("ompl"),
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


class _Lock:
    def __init__(self, root: str):
        self.path = os.path.join(root, _LOCK)
        self.fd = None

    def __enter__(self):
        for _ in range(2):
            try:
                self.fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                os.write(self.fd, str(os.getpid()).encode())
                return self
            except FileExistsError:
                try:
                    with open(self.path) as fh:
                        pid = int(fh.read().strip() or 0)
                except (OSError, ValueError):
                    pid = 0
                if pid > 0 and pid != os.getpid() and _alive(pid):
                    raise DatasetError(
                        f"another `dataset generate` (pid {pid}) is writing {os.path.dirname(self.path)}; "
                        f"wait for it, or delete {self.path} if that process is not a generate run"
                    ) from None
                os.unlink(self.path)  # stale lock of a killed run
        raise DatasetError(f"cannot take the lock {self.path}")

    def __exit__(self, *exc):
        if self.fd is not None:
            os.close(self.fd)
            try:
                os.unlink(self.path)
            except FileNotFoundError:
                pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _summary_from_shards(root: str, entry: dict) -> dict:
    costs, lengths, infos, wps, times = [], [], [], [], []
    failures: List[dict] = []
    time_limited = 0
    for sh in entry["shards"]:
        a = read_shard(os.path.join(root, sh["file"]), sh["sha256"])
        costs.append(a["cost"])
        lengths.append(a["length"])
        infos.append(a["info_gain"])
        wps.append(np.diff(a["path_offsets"]))
        times.append(a["plan_time"])
        time_limited += int(np.sum(a["plan_time"] >= 0.98 * a["time_limit"]))
        failures += [{"index": int(i), "reason": str(r)}
                     for i, r in zip(a["failed_index"], a["failed_reason"])]
    cat = (lambda xs: np.concatenate(xs) if xs else np.zeros(0))
    costs, lengths, infos, wps, times = map(cat, (costs, lengths, infos, wps, times))

    def describe(x):
        if x.size == 0:
            return None
        return {"mean": float(np.mean(x)), "std": float(np.std(x)), "min": float(np.min(x)),
                "median": float(np.median(x)), "max": float(np.max(x))}

    reasons: Dict[str, int] = {}
    for f in failures:
        reasons[f["reason"]] = reasons.get(f["reason"], 0) + 1
    scenes = int(costs.size + len(failures))
    return {
        "scenes": scenes,
        "examples": int(costs.size),
        "failures": len(failures),
        "failure_rate": (len(failures) / scenes) if scenes else 0.0,
        "failure_reasons": reasons,
        "time_limited": time_limited,
        "cost": describe(costs),
        "length": describe(lengths),
        "info_gain_nats": describe(infos),
        "waypoints": describe(wps.astype(float)),
        "plan_time_s": describe(times),
        "plan_time_total_s": float(np.sum(times)),
        "bytes": int(sum(sh["bytes"] for sh in entry["shards"])),
    }, failures


def _update_counts(manifest: dict) -> None:
    counts: Dict[str, Dict[str, int]] = {}
    for entry in manifest["subsets"].values():
        n = sum(sh["examples"] for sh in entry["shards"])
        counts.setdefault(entry["split"], {})
        counts[entry["split"]][entry["family"]] = counts[entry["split"]].get(entry["family"], 0) + n
    manifest["counts"] = counts


def _check_args(n_scenes, seed, workers, family, split, node_budget, time_limit, executor,
                shard_size, planner):
    if isinstance(n_scenes, bool) or int(n_scenes) != n_scenes or n_scenes < 1:
        raise ValueError(f"n_scenes must be a positive integer, got {n_scenes!r}")
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    if not isinstance(split, str) or not split or not all(c.isalnum() or c in "_." for c in split):
        raise ValueError(f"split must be a non-empty name of letters, digits, '_' or '.', got {split!r}")
    if node_budget is not None and (int(node_budget) != node_budget or node_budget < 1):
        raise ValueError(f"node_budget must be a positive integer or None, got {node_budget!r}")
    if not (time_limit > 0 and math.isfinite(time_limit)):
        raise ValueError(f"time_limit must be a positive number of seconds, got {time_limit!r}")
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    if int(shard_size) != shard_size or shard_size < 1:
        raise ValueError(f"shard_size must be a positive integer, got {shard_size!r}")
    if not isinstance(planner, str):
        raise ValueError(f"planner must be a planner name, got {planner!r}")


def _check_alpha(alpha):
    """``None``, a float, or a non-empty list of floats (all finite and >= 0, per nat)."""
    if alpha is None:
        return None
    values = list(alpha) if isinstance(alpha, (list, tuple, np.ndarray)) else [alpha]
    try:
        values = [float(a) for a in values]
    except (TypeError, ValueError):
        raise ValueError(f"alpha must be a number or a list of numbers (per nat), got {alpha!r}") from None
    if not values or not all(math.isfinite(a) and a >= 0.0 for a in values):
        raise ValueError(f"alpha must be finite and >= 0 (per nat), got {alpha!r}")
    return values if isinstance(alpha, (list, tuple, np.ndarray)) else values[0]


# ---------------------------------------------------------------------------- generate


def generate(
    out_dir: str,
    n_scenes: int,
    seed: int,
    workers: int = 2,
    family: str = "literature",
    split: str = "train",
    node_budget: Optional[int] = DEFAULT_NODE_BUDGET,
    time_limit: float = DEFAULT_TIME_LIMIT,
    executor: str = "process",
    address: Optional[str] = None,
    progress: bool = True,
    shard_size: int = DEFAULT_SHARD_SIZE,
    planner: str = "ri-rrtstar",
    alpha: Optional[float] = None,
    n_triangles: int = 5,
    circle_radius: float = 0.1,
    labeller: str = DEFAULT_LABELLER,
) -> dict:
    """Generate (or resume) one subset ``(split, family)`` of a dataset in ``out_dir``.

    Parameters
    ----------
    out_dir : str
        Dataset root (created if needed). Several subsets (e.g. ``train/literature``,
        ``test/literature``, ``test/circle``) live side by side under one manifest.
    n_scenes : int
        Number of scenes ``0 .. n_scenes - 1`` to label (examples = scenes - failures).
        Rerunning with a larger ``n_scenes`` extends the subset.
    seed : int
        Base seed (>= 0); see the module docstring for the per-scene derivation.
    workers : int
        Worker processes (``process``), CPUs to request (local ``ray``); ignored by ``serial``.
    family : {"literature", "circle"}
    split : str
        Split name (``train``, ``val``, ``test``, ...); part of the seed derivation, so splits
        never share scenes.
    node_budget : int or None
        RI-RRT* node budget per scene (the convergence-justified budget); ``None``: time only
        (not reproducible).
    time_limit : float
        Safety cap in seconds per scene.
    executor : {"process", "serial", "ray"}
        Local process pool (``spawn`` context), in-process loop, or a Ray cluster.
    address : str, optional
        Ray cluster address (``ray`` executor; default: start a local instance).
    progress : bool
        tqdm progress bar (scenes, rate, ETA, failures).
    shard_size : int
        Scenes per shard (fixed for a subset).
    planner : str
        Planner name passed to the labeller.
    alpha : float or sequence of float, optional
        Information weight, cost per nat (default: the scene generator's 0.3 bits). A sequence
        makes a multi-alpha subset: scene ``k`` uses ``alpha[scene_seed % len(alpha)]`` (see
        :func:`scene_alpha`; stored per example), the data of a model with the alpha input
        channel (``ompl-belief train --alpha-channel``).
    n_triangles : int
        Triangles per scene.
    circle_radius : float
        Radius of the extra circle of the ``circle`` family.
    labeller : str
        ``"module:function"`` with the signature of :func:`ompl_belief.planning.plan`
        (default); imported inside the workers.

    Returns
    -------
    dict
        The subset summary (also stored in the manifest): scenes, examples, failures, failure
        reasons, cost/length/info-gain/waypoint/plan-time statistics, bytes, wall time of this
        run, shards written and skipped.

    Raises
    ------
    DatasetError
        The subset exists with other parameters, a finished shard fails its hash check
        (:class:`~ompl_belief.dataset.format.CorruptShardError`), another generate run holds
        the lock, or (when extending a subset) the current code re-labels a stored scene
        differently (see :func:`_check_replay`).
    """
    _check_args(n_scenes, seed, workers, family, split, node_budget, time_limit, executor,
                shard_size, planner)
    n_scenes, seed, workers, shard_size = int(n_scenes), int(seed), int(workers), int(shard_size)
    alpha = _check_alpha(alpha)
    node_budget = None if node_budget is None else int(node_budget)
    if executor == "ray":
        _import_ray()
    root = os.path.abspath(out_dir)
    os.makedirs(root, exist_ok=True)
    t_start = time.perf_counter()
    with _Lock(root):
        manifest_path = os.path.join(root, MANIFEST)
        if os.path.exists(manifest_path):
            manifest = read_manifest(root)
        else:
            manifest = {"format": FORMAT, "subsets": {}, "counts": {}}
        manifest["generator"] = _generator_info()
        params = {
            "split": split, "family": family, "seed": seed, "shard_size": shard_size,
            "planner": planner, "node_budget": node_budget, "time_limit": float(time_limit),
            "alpha": alpha, "n_triangles": int(n_triangles),
            "circle_radius": float(circle_radius), "labeller": labeller,
            "seed_derivation": "SeedSequence(seed, spawn_key=(sha256(family/split)[:4], k))",
        }
        digest = _params_digest(params)
        key = subset_key(split, family)
        sdir = subset_dir(split, family)
        entry = manifest["subsets"].get(key)
        if entry is not None and entry["params_digest"] != digest and not any(
            os.path.exists(os.path.join(root, sh["file"])) for sh in entry["shards"]
        ):
            entry = None  # the user deleted the subset's shards: start it again
        if entry is not None and entry["params_digest"] != digest:
            diff = {k: (entry["params"].get(k), v) for k, v in params.items()
                    if entry["params"].get(k) != v}
            raise DatasetError(
                f"subset {key} in {root} was generated with other parameters "
                f"(stored -> requested: {diff}); use another --out or --split, or delete "
                f"{os.path.join(root, sdir)} to start that subset again"
            )
        if entry is None:
            entry = {"split": split, "family": family, "seed": seed, "shard_size": shard_size,
                     "params": params, "params_digest": digest, "shards": []}
            manifest["subsets"][key] = entry
        entry["n_scenes"] = n_scenes
        os.makedirs(os.path.join(root, sdir), exist_ok=True)
        for d in (root, os.path.join(root, sdir)):  # partial writes of a killed run
            for fn in os.listdir(d):
                if ".npz.tmp-" in fn or fn.startswith(MANIFEST + ".tmp-"):
                    os.unlink(os.path.join(d, fn))

        n_shards = (n_scenes + shard_size - 1) // shard_size
        ranges = [(s * shard_size, min((s + 1) * shard_size, n_scenes)) for s in range(n_shards)]
        listed = {sh["file"]: sh for sh in entry["shards"]}
        kept: Dict[int, dict] = {}
        todo: List[int] = []
        for s, (start, stop) in enumerate(ranges):
            rel = f"{sdir}/shard-{s:05d}.npz"
            path = os.path.join(root, rel)
            sh = listed.get(rel)
            if sh is not None and os.path.exists(path) and (sh["start"], sh["stop"]) == (start, stop):
                actual = sha256_file(path)
                if actual != sh["sha256"]:
                    raise CorruptShardError(
                        f"shard {path} does not match the SHA-256 recorded in {manifest_path} "
                        f"(expected {sh['sha256'][:16]}..., got {actual[:16]}...): it is corrupt "
                        "or was replaced; delete it and rerun generate to regenerate it"
                    )
                kept[s] = sh
            elif os.path.exists(path):
                a = read_shard(path)  # raises CorruptShardError naming the file
                meta = json.loads(str(a["meta"]))
                if (meta.get("params_digest"), meta.get("start"), meta.get("stop")) == (digest, start, stop):
                    kept[s] = _shard_entry(rel, path, a)  # finished just before a kill
                else:
                    todo.append(s)  # stale range (n_scenes changed): regenerate
            else:
                todo.append(s)
        entry["shards"] = [kept[s] for s in sorted(kept)]
        _update_counts(manifest)
        write_manifest(root, manifest)

        if kept and todo:
            _check_replay(root, kept[max(kept)], family, split, seed, params, labeller)
        done_scenes = sum(ranges[s][1] - ranges[s][0] for s in kept)
        fails_so_far = sum(sh["failures"] for sh in kept.values())
        tasks = (
            {"index": k, "family": family, "split": split, **scene_seeds(seed, family, split, k),
             "params": params, "labeller": labeller}
            for s in todo for k in range(*ranges[s])
        )
        buffers: Dict[int, dict] = {s: {"examples": [], "failures": [], "left": ranges[s][1] - ranges[s][0]}
                                    for s in todo}
        bar = _progress(n_scenes, done_scenes, progress, f"{key}")
        mark = t_start
        errors = 0
        try:
            for rec in (_EXECUTORS[executor](tasks, workers, address) if todo else ()):
                s = rec["index"] // shard_size
                buf = buffers[s]
                if "failed" in rec:
                    buf["failures"].append({"index": rec["index"], "reason": rec["failed"]})
                    fails_so_far += 1
                    errors += rec["failed"].startswith(("planner error", "scene error"))
                else:
                    buf["examples"].append(rec)
                buf["left"] -= 1
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(failures=fails_so_far, refresh=False)
                if buf["left"] == 0:
                    if errors and not buf["examples"] and all(
                        f["reason"].startswith(("planner error", "scene error")) for f in buf["failures"]
                    ):
                        raise RuntimeError(
                            f"every scene of shard {s} of {key} failed with an error, e.g. "
                            f"{buf['failures'][0]['reason']}; fix the cause and rerun (finished "
                            "shards are kept)"
                        )
                    start, stop = ranges[s]
                    meta = {"format": FORMAT, "subset": key, "split": split, "family": family,
                            "shard": s, "start": start, "stop": stop, "params_digest": digest,
                            "encoding_version": ENCODING_VERSION}
                    arrays = pack_examples(meta, buf["examples"], buf["failures"])
                    rel = f"{sdir}/shard-{s:05d}.npz"
                    path = os.path.join(root, rel)
                    atomic_write_bytes(path, npz_bytes(arrays))
                    kept[s] = _shard_entry(rel, path, arrays)
                    entry["shards"] = [kept[i] for i in sorted(kept)]
                    _update_counts(manifest)
                    mark = _add_wall_time(entry, mark)
                    write_manifest(root, manifest)
                    del buffers[s]
        finally:
            if bar is not None:
                bar.close()
        summary, failures = _summary_from_shards(root, entry)
        summary["wall_time_s"] = time.perf_counter() - t_start
        mark = _add_wall_time(entry, mark)
        summary["wall_time_total_s"] = entry["wall_time_total_s"]
        summary["shards_written"] = len(todo)
        summary["shards_skipped"] = len(ranges) - len(todo)
        summary["executor"] = executor
        summary["workers"] = workers
        entry["summary"] = summary
        entry["failures"] = failures
        _update_counts(manifest)
        write_manifest(root, manifest)
    if summary["time_limited"]:
        print(f"warning: {summary['time_limited']} scenes of {key} stopped at the time limit "
              f"({time_limit} s) before the node budget; they are not reproducible. Raise "
              "--time-limit.", file=sys.stderr)
    return summary


def _check_replay(root: str, shard: dict, family: str, split: str, seed: int, params: dict,
                  labeller: str) -> None:
    """Before extending a subset, re-label the first stored example of its last finished shard
    and require the identical path and cost.

    The parameter digest cannot see code: a planner, validity or scene-generator change between
    two runs would otherwise mix labels of two behaviours in one subset. Costs one labelling
    (a few seconds) per resumed run. Raises :class:`DatasetError` on any difference.
    """
    path = os.path.join(root, shard["file"])
    records = unpack_shard(read_shard(path, shard["sha256"]))
    if not records:
        return
    stored = records[0]
    k = int(stored["index"])
    task = {"index": k, "family": family, "split": split, **scene_seeds(seed, family, split, k),
            "params": params, "labeller": labeller}
    rec = label_scene(task)
    fresh = pack_examples({}, [] if "failed" in rec else [rec], [])
    same = ("failed" not in rec and np.array_equal(fresh["means"], stored["means"])
            and np.array_equal(fresh["covs"], stored["covs"])
            and float(fresh["cost"][0]) == float(stored["cost"]))
    if not same:
        got = rec.get("failed") or f"cost {float(fresh['cost'][0])!r}"
        raise DatasetError(
            f"the code labels scene {split}/{family}/{k} differently from the stored label in "
            f"{path} (stored cost {float(stored['cost'])!r}, now {got}): the planner, validity "
            "or scene code changed since this subset was started, and extending it would mix "
            "two labellers. Finish it with the version that started it (see the manifest's "
            "'generator'), or write the new labels to another --out"
        )


def _add_wall_time(entry: dict, mark: float) -> float:
    """Accumulate generation wall time over all runs (killed runs count up to their last shard)."""
    now = time.perf_counter()
    entry["wall_time_total_s"] = float(entry.get("wall_time_total_s", 0.0)) + (now - mark)
    return now


def _shard_entry(rel: str, path: str, arrays: dict) -> dict:
    meta = json.loads(str(arrays["meta"]))
    return {
        "file": rel,
        "start": int(meta["start"]),
        "stop": int(meta["stop"]),
        "examples": int(arrays["index"].shape[0]),
        "failures": int(arrays["failed_index"].shape[0]),
        "sha256": sha256_file(path),
        "content_sha256": content_digest(arrays),
        "bytes": os.path.getsize(path),
    }


def _progress(total: int, initial: int, enabled: bool, desc: str):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="scene", dynamic_ncols=True,
                smoothing=0.05)
