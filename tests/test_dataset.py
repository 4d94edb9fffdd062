"""Tests for ompl_belief.dataset: format, determinism, resumability, corruption, loading, CLI."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

from ompl_belief.belief import propagate
from ompl_belief.dataset import (
    FORMAT,
    CorruptShardError,
    DatasetError,
    generate,
    load_examples,
    load_records,
    scene_seeds,
    show,
    stats,
)
from ompl_belief.dataset.format import SHARD_KEYS, TIMING_KEYS, read_shard

HERE = os.path.dirname(os.path.abspath(__file__))


def _real_planner_available() -> bool:
    """The real planner is used once it imports and solves a tiny problem."""
    if os.environ.get("OMPL_BELIEF_TEST_FAKE_LABELLER"):
        return False
    try:
        from ompl_belief.planning import plan
        from ompl_belief.scenes import literature_scene

        plan(literature_scene(0), time_limit=5.0, seed=1, max_nodes=20)
    except Exception:  # noqa: BLE001 - planner modules still being written
        return False
    return True


REAL = _real_planner_available()
#: The real RI-RRT* with a small node budget once it exists; a fake straight-line labeller
#: (below) before that. Both are deterministic in the plan seed.
LABELLER = "ompl_belief.planning:plan" if REAL else "test_dataset:fake_plan"
NODES = 300


def fake_plan(problem, planner="ri-rrtstar", time_limit=10.0, seed=None, max_nodes=None,
              progress=False):
    """Deterministic stand-in: straight line start -> target centre, seeded jitter, one
    measurement at the end; 'fails' for one seed in eight."""
    rng = np.random.default_rng(seed)
    if seed % 8 == 0:
        return SimpleNamespace(solved=False)
    n = int(rng.integers(3, 12))
    t = np.linspace(0.0, 1.0, n)[:, None]
    goal = 0.5 * (problem.target.lo + problem.target.hi)
    means = (1 - t) * problem.start_mean + t * goal
    means[1:-1] += rng.normal(0, 0.01, (n - 2, 2))
    W3 = np.array([problem.W[0, 0], problem.W[0, 1], problem.W[1, 1]])
    covs = [np.array([problem.start_cov[0, 0], problem.start_cov[0, 1], problem.start_cov[1, 1]])]
    for k in range(1, n):
        covs.append(propagate(covs[-1], np.linalg.norm(means[k] - means[k - 1]), W3))
    covs[-1] = np.array([1e-5, 0.0, 1e-5])
    covs = np.array(covs)
    length = float(np.sum(np.linalg.norm(np.diff(means, axis=0), axis=1)))
    return SimpleNamespace(solved=True, means=means, covs=covs, cost=length + 0.1, length=length,
                           info_gain=0.1 / max(problem.alpha, 1e-9), time=1e-3 * n,
                           num_nodes=max_nodes or 0, first_solution_time=None)


def _gen(out, n, seed=3, **kw):
    kw.setdefault("labeller", LABELLER)
    kw.setdefault("node_budget", NODES)
    kw.setdefault("time_limit", 60.0)
    kw.setdefault("shard_size", 3)
    kw.setdefault("progress", False)
    kw.setdefault("executor", "serial")
    return generate(str(out), n, seed, **kw)


def _shards(root):
    man = json.load(open(os.path.join(root, "manifest.json")))
    out = {}
    for key, entry in man["subsets"].items():
        for sh in entry["shards"]:
            out[sh["file"]] = sh
    return out


def _assert_same_content(a, b):
    sa, sb = _shards(a), _shards(b)
    assert sorted(sa) == sorted(sb)
    for f in sa:
        assert sa[f]["content_sha256"] == sb[f]["content_sha256"], f
        xa = read_shard(os.path.join(a, f))
        xb = read_shard(os.path.join(b, f))
        for k in SHARD_KEYS:
            if k not in TIMING_KEYS:
                np.testing.assert_array_equal(xa[k], xb[k], err_msg=f"{f}:{k}")


N = 7  # scenes per subset in the shared fixture (shards of 3: 3 + 3 + 1)


@pytest.fixture(scope="module")
def base_ds(tmp_path_factory):
    """One serial reference run, reused by several tests (copy before mutating)."""
    root = tmp_path_factory.mktemp("base")
    summary = _gen(root, N)
    return str(root), summary


# ---------------------------------------------------------------------------- seeds and format


def test_scene_seeds_depend_on_seed_family_split_index_only():
    a = scene_seeds(1, "literature", "train", 5)
    assert a == scene_seeds(1, "literature", "train", 5)
    others = [scene_seeds(2, "literature", "train", 5), scene_seeds(1, "circle", "train", 5),
              scene_seeds(1, "literature", "test", 5), scene_seeds(1, "literature", "train", 6)]
    for o in others:
        assert o["scene_seed"] != a["scene_seed"]
    assert all(1 <= scene_seeds(0, "literature", "train", k)["plan_seed"] < 2**31 for k in range(50))


def test_generate_writes_documented_format(base_ds):
    root, summary = base_ds
    man = json.load(open(os.path.join(root, "manifest.json")))
    assert man["format"] == FORMAT == "ompl-belief/dataset@1"
    assert man["generator"]["encoding_version"] == 1
    entry = man["subsets"]["train/literature"]
    assert [(s["start"], s["stop"]) for s in entry["shards"]] == [(0, 3), (3, 6), (6, 7)]
    assert summary["scenes"] == N
    assert summary["examples"] + summary["failures"] == N
    assert man["counts"]["train"]["literature"] == summary["examples"]
    assert len(entry["failures"]) == summary["failures"]
    for sh in entry["shards"]:
        a = read_shard(os.path.join(root, sh["file"]), sh["sha256"])
        assert tuple(sorted(a)) == tuple(sorted(SHARD_KEYS))
        assert a["means"].dtype == np.float32 and a["vertices"].dtype == np.float32
        assert np.all(a["node_budget"] == NODES)
        # plain numpy can read it, without pickle
        with np.load(os.path.join(root, sh["file"]), allow_pickle=False) as z:
            assert json.loads(str(z["meta"]))["format"] == FORMAT


def test_records_roundtrip_problem_exactly(base_ds):
    root, _ = base_ds
    from ompl_belief.dataset.generate import make_scene

    exs = load_examples(root, split="train")
    assert len(exs) >= 1
    for ex in exs:
        s = scene_seeds(3, "literature", "train", ex.index)
        assert ex.scene_seed == s["scene_seed"] and ex.plan_seed == s["plan_seed"]
        ref = make_scene("literature", s["scene_seed"], s["circle_seed"],
                         name=f"train/literature/{ex.index}")
        assert ex.problem.to_dict() == ref.to_dict()
        assert ex.means.shape[1] == 2 and ex.covs.shape == (len(ex.means), 3)
        assert ex.cost > 0


# ---------------------------------------------------------------------------- determinism


def test_generation_is_deterministic_and_worker_independent(base_ds, tmp_path):
    root, _ = base_ds
    other = tmp_path / "procs"
    _gen(other, N, executor="process", workers=2)
    _assert_same_content(root, str(other))
    if not REAL:  # the fake labeller has no timing noise: whole files are identical
        for f in _shards(root):
            assert open(os.path.join(root, f), "rb").read() == open(other / f, "rb").read()


def test_rerun_skips_finished_shards(base_ds, tmp_path):
    root, _ = base_ds
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    before = {f: os.path.getmtime(copy / f) for f in _shards(str(copy))}
    t = time.perf_counter()
    summary = _gen(copy, N)
    assert summary["shards_written"] == 0 and summary["shards_skipped"] == 3
    assert time.perf_counter() - t < 5.0
    assert {f: os.path.getmtime(copy / f) for f in before} == before


def test_extending_n_scenes_keeps_full_shards(base_ds, tmp_path):
    root, _ = base_ds
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    summary = _gen(copy, N + 2, progress=True)  # last shard (6, 7) becomes (6, 9)
    assert summary["shards_written"] == 1 and summary["shards_skipped"] == 2
    ranges = [(s["start"], s["stop"]) for s in _shards(str(copy)).values()]
    assert sorted(ranges) == [(0, 3), (3, 6), (6, 9)]


def test_extending_with_changed_labeller_code_is_refused(base_ds, tmp_path, monkeypatch):
    """Same parameters, different behaviour (a code change): resuming must not mix labellers."""
    import importlib

    root, _ = base_ds
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    module, _, attr = LABELLER.partition(":")
    mod = importlib.import_module(module)
    original = getattr(mod, attr)

    def changed(problem, **kw):  # e.g. a planner edit that changes the random stream
        kw["seed"] = kw["seed"] + 1
        return original(problem, **kw)

    monkeypatch.setattr(mod, attr, changed)
    with pytest.raises(DatasetError, match=r"labels scene train/literature/3 differently.*"
                                           r"shard-00001\.npz.*another --out"):
        _gen(copy, N + 2)
    monkeypatch.setattr(mod, attr, original)
    assert _gen(copy, N + 2)["shards_written"] == 1  # unchanged code extends it


def test_alpha_bits_option_makes_a_multi_alpha_subset():
    import argparse

    from ompl_belief.belief import alpha_from_bits
    from ompl_belief.dataset.cli import add_dataset_commands
    from ompl_belief.dataset.generate import scene_alpha

    parser = argparse.ArgumentParser()
    add_dataset_commands(parser.add_subparsers(dest="command"))
    base = ["dataset", "generate", "--scenes", "2", "--out", "x", "--seed", "1"]
    assert parser.parse_args(base + ["--alpha-bits", "0.3"]).alpha_bits == alpha_from_bits(0.3)
    multi = parser.parse_args(base + ["--alpha-bits", "0,0.3,1"]).alpha_bits
    assert multi == [0.0, alpha_from_bits(0.3), alpha_from_bits(1.0)]
    assert parser.parse_args(base).alpha_bits is None
    with pytest.raises(SystemExit):
        parser.parse_args(base + ["--alpha-bits", "0,-1"])
    assert [scene_alpha(multi, s) for s in (3, 4, 5)] == [multi[0], multi[1], multi[2]]
    assert scene_alpha(None, 7) is None and scene_alpha(0.5, 7) == 0.5
    with pytest.raises(ValueError, match="alpha must be finite and >= 0"):
        generate("/tmp/unused-ds", 2, 0, alpha=[0.1, float("nan")])


def test_other_parameters_are_refused(base_ds, tmp_path):
    root, _ = base_ds
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    with pytest.raises(DatasetError, match=r"other parameters.*'seed': \(3, 4\).*delete"):
        _gen(copy, N, seed=4)
    shutil.rmtree(copy / "train-literature")  # the documented way to start the subset again
    summary = _gen(copy, 2, seed=4)
    assert summary["scenes"] == 2


def test_killed_run_resumes_to_identical_dataset(base_ds, tmp_path):
    root, _ = base_ds
    out = tmp_path / "killed"
    code = (
        "import ompl_belief\n"
        "from ompl_belief.dataset import generate\n"
        f"generate({str(out)!r}, {N}, 3, workers=1, executor='serial', shard_size=3, "
        f"node_budget={NODES}, time_limit=60.0, progress=False, labeller={LABELLER!r})\n"
    )
    # slow the labeller down (same results, resolved by import path) so the kill lands mid-way
    mod, fn = LABELLER.split(":")
    code = (f"import importlib, time\nm = importlib.import_module({mod!r})\n_f = m.{fn}\n"
            f"m.{fn} = lambda *a, **k: (time.sleep(0.3), _f(*a, **k))[1]\n") + code
    env = dict(os.environ, PYTHONPATH=HERE + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, start_new_session=True)
    first = out / "train-literature" / "shard-00000.npz"
    deadline = time.time() + 120
    try:
        while not first.exists() and proc.poll() is None and time.time() < deadline:
            time.sleep(0.02)
        assert first.exists(), "the first shard was never written"
        assert proc.poll() is None, "the run finished before it could be killed"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert not (out / "train-literature" / "shard-00002.npz").exists()
    summary = _gen(out, N)
    assert summary["shards_skipped"] >= 1
    _assert_same_content(root, str(out))


# ---------------------------------------------------------------------------- corruption


def _first_shard(root):
    return sorted(_shards(root))[0]


def test_truncated_shard_gives_clear_error(base_ds, tmp_path):
    root, _ = base_ds
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    f = copy / _first_shard(str(copy))
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    with pytest.raises(CorruptShardError, match=r"shard-00000\.npz.*delete it and rerun"):
        load_records(str(copy))
    with pytest.raises(CorruptShardError, match=r"shard-00000\.npz.*delete it and rerun"):
        _gen(copy, N)
    # the unverified path still fails clearly (zip/npy level)
    with pytest.raises(CorruptShardError, match=r"shard-00000\.npz.*(corrupt|truncated)"):
        load_records(str(copy), verify=False)
    # the documented fix works
    f.unlink()
    _gen(copy, N)
    _assert_same_content(root, str(copy))


def test_flipped_byte_gives_hash_mismatch(base_ds, tmp_path):
    root, _ = base_ds
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    f = copy / _first_shard(str(copy))
    data = bytearray(f.read_bytes())
    data[len(data) // 3] ^= 0xFF
    f.write_bytes(bytes(data))
    with pytest.raises(CorruptShardError, match=r"shard-00000\.npz.*SHA-256"):
        stats(str(copy))


def test_corrupt_manifest_and_missing_dir(base_ds, tmp_path):
    root, _ = base_ds
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    (copy / "manifest.json").write_text('{"format": "ompl-belief/data')
    with pytest.raises(CorruptShardError, match=r"manifest\.json.*delete it and rerun"):
        load_records(str(copy))
    # deleting the manifest and rerunning adopts the finished shards
    (copy / "manifest.json").unlink()
    summary = _gen(copy, N)
    assert summary["shards_written"] == 0
    _assert_same_content(root, str(copy))
    with pytest.raises(FileNotFoundError, match="not a dataset directory"):
        load_records(str(tmp_path))


def test_unlisted_shard_from_a_kill_is_adopted(base_ds, tmp_path):
    """Killed between the shard rename and the manifest rewrite."""
    root, _ = base_ds
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    man = json.load(open(copy / "manifest.json"))
    man["subsets"]["train/literature"]["shards"] = man["subsets"]["train/literature"]["shards"][:1]
    (copy / "manifest.json").write_text(json.dumps(man))
    summary = _gen(copy, N)
    assert summary["shards_written"] == 0
    _assert_same_content(root, str(copy))


# ---------------------------------------------------------------------------- loading


def test_torch_dataset_renders_at_any_resolution(base_ds):
    torch = pytest.importorskip("torch")
    from ompl_belief.dataset import BeliefPathDataset
    from ompl_belief.learning import encode_problem, label_tube

    root, summary = base_ds
    ds = BeliefPathDataset(root, split="train")
    assert len(ds) == summary["examples"]
    x, y = ds[0]
    assert x.shape == (3, 64, 64) and y.shape == (1, 64, 64)
    assert x.dtype == torch.float32 and y.dtype == torch.float32
    assert set(np.unique(y.numpy())) <= {0.0, 1.0} and y.sum() > 0
    ex = load_examples(root, split="train")[0]
    np.testing.assert_array_equal(x.numpy(), encode_problem(ex.problem, (64, 64)))
    np.testing.assert_array_equal(
        y.numpy()[0], label_tube(ex.means, ex.covs, ex.problem.chi2, ex.problem.W, (64, 64)))
    big = BeliefPathDataset(root, split="train", shape=(96, 80), cache=True)
    xb, yb = big[0]
    assert xb.shape == (3, 96, 80) and yb.shape == (1, 96, 80)
    assert big[0][0] is xb  # cached
    loader = torch.utils.data.DataLoader(ds, batch_size=2, shuffle=False)
    xs, ys = next(iter(loader))
    assert xs.shape[1:] == (3, 64, 64) and ys.shape[1:] == (1, 64, 64)
    with pytest.raises(DatasetError, match="available"):
        BeliefPathDataset(root, split="nope")


def test_splits_are_explicit_and_disjoint(base_ds, tmp_path):
    root, _ = base_ds
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    _gen(copy, 2, split="test")
    _gen(copy, 2, split="test", family="circle")
    man = json.load(open(copy / "manifest.json"))
    assert set(man["subsets"]) == {"train/literature", "test/literature", "test/circle"}
    train = load_records(str(copy), split="train")
    test = load_records(str(copy), split="test")
    assert {r["family"] for r in test} <= {"literature", "circle"}
    assert not {r["scene_seed"] for r in train} & {r["scene_seed"] for r in test}
    circle = load_examples(str(copy), split="test", family="circle")
    for ex in circle:
        assert any(hasattr(o, "radius") and o.radius == 0.1 for o in ex.problem.world.obstacles)
    s = stats(str(copy))
    assert set(s["subsets"]) == set(man["subsets"])
    assert s["examples"] == sum(v for fam in s["counts"].values() for v in fam.values())


def test_stats_and_show(base_ds, tmp_path):
    root, summary = base_ds
    s = stats(root)
    sub = s["subsets"]["train/literature"]["summary"]
    assert sub["examples"] == summary["examples"] and sub["complete"]
    assert s["bytes_per_example"] > 0
    png = tmp_path / "fig3.png"
    show(root, 0, str(png), shape=(48, 48))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(DatasetError, match="out of range"):
        show(root, 999, str(png))


def test_cli_commands(base_ds, tmp_path, capsys):
    import argparse

    from ompl_belief.dataset.cli import add_dataset_commands

    root, _ = base_ds
    parser = argparse.ArgumentParser(prog="ompl-belief")
    add_dataset_commands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["dataset", "stats", root])
    assert args.func(args) == 0
    assert "train/literature" in capsys.readouterr().out
    png = tmp_path / "x.png"
    args = parser.parse_args(["dataset", "show", root, "--index", "0", "--out", str(png)])
    assert args.func(args) == 0 and png.exists()
    args = parser.parse_args(["dataset", "generate", "--scenes", "5", "--out", str(tmp_path / "d"),
                              "--workers", "3", "--seed", "1", "--family", "circle", "--split",
                              "val", "--node-budget", "100", "--time-limit", "9",
                              "--executor", "serial", "--address", "x:1"])
    assert (args.scenes, args.workers, args.family, args.split, args.node_budget,
            args.time_limit, args.executor, args.address) == (5, 3, "circle", "val", 100, 9.0,
                                                              "serial", "x:1")
    with pytest.raises(SystemExit):
        parser.parse_args(["dataset", "generate", "--scenes", "0", "--out", "d", "--seed", "1"])


def test_bad_arguments():
    with pytest.raises(ValueError, match="family"):
        generate("/tmp/unused-ds", 3, 0, family="maze")
    with pytest.raises(ValueError, match="n_scenes"):
        generate("/tmp/unused-ds", 0, 0)
    with pytest.raises(ValueError, match="split"):
        generate("/tmp/unused-ds", 3, 0, split="a/b")


# ---------------------------------------------------------------------------- ray


def test_ray_executor_matches_serial(base_ds, tmp_path, monkeypatch):
    """A real local Ray instance (started by generate itself with num_cpus=workers); ~5 s."""
    ray = pytest.importorskip("ray")
    root, _ = base_ds
    out = tmp_path / "ray"
    monkeypatch.setenv("PYTHONPATH", HERE + os.pathsep + os.environ.get("PYTHONPATH", ""))
    assert not ray.is_initialized()
    summary = _gen(out, N, executor="ray", workers=2)
    assert not ray.is_initialized()  # generate shuts down the instance it started
    assert summary["executor"] == "ray"
    _assert_same_content(root, str(out))
