"""Training of the path-density U-Net: BCE, Adam, step lr, early stopping, exact resume.

Recipe (the paper's defaults)
-----------------------------
Binary cross-entropy on the logits (:class:`torch.nn.BCEWithLogitsLoss`, mean over pixels),
Adam, batch 32, learning rate ``lr`` (1e-4) for epochs ``1 .. lr_drop_epoch`` and ``lr_after``
(1e-5) afterwards (:class:`torch.optim.lr_scheduler.MultiStepLR`). After every epoch the loss on
the ``val`` split is computed; the weights with the lowest validation loss are kept (written to
``OUT/best.pt`` whenever they improve) and training stops after ``patience`` epochs without
improvement.

Data
----
Every example is rendered once (O/T/I input float32, label uint8) into two in-memory tensors,
so only the first pass pays for rendering (``workers`` processes can share it). Batches are
drawn from a permutation ``torch.randperm(n, generator=g)`` whose generator is seeded by
``(seed, epoch)``: the order of epoch ``e`` does not depend on anything that happened before,
which makes resuming exact. The last, smaller batch is kept.

Reproducibility and resume
--------------------------
``torch.manual_seed(seed)`` before building the model fixes the initialisation. ``OUT/checkpoint.pt``
(written atomically after every epoch) holds the model, optimizer and scheduler states, the
epoch, the torch/numpy/python RNG states, the loss history, the best weights so far and the
arguments. Rerunning with ``resume=True`` continues from it and reproduces, bit for bit on the
CPU, the loss curve and weights of an unbroken run (same thread count; the checkpoint records
it and a resumed run reuses it). ``epochs`` may be raised on resume to train longer; the other
arguments must match (a clear ``ValueError`` says which differ).

Threads
-------
``threads=None`` uses ``len(os.sched_getaffinity(0))`` (the CPUs this process may run on, 2 on
the project machine): conv training on 64x64 batches scales to the physical cores. Intra-op
results depend on the thread count, hence it is part of the resume contract. **When other
CPU-heavy processes run** (e.g. dataset generation), pass ``threads=1``: measured here with both
cores busy, one thread trained a batch of 32 in ~0.36 s versus ~0.8-1.9 s with two
over-subscribed OpenMP threads. The previous setting is restored when ``train`` returns.

Outputs in ``OUT``
------------------
``checkpoint.pt``, ``best.pt`` (weights file, :mod:`ompl_belief.learning.weights`),
``metrics.json`` (history, best epoch, validation metrics, timing) and ``loss_curve.png``.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import random
import time
from typing import Optional, Sequence

import numpy as np
import torch
from torch import nn

from .._io import atomic_write_bytes
from .encoding import CHANNELS, ENCODING_VERSION, channels_for
from .inference import num_threads
from .model import UNet, UNetConfig, check_grid
from .weights import atomic_torch_save, save_weights

__all__ = ["train", "dataset_identity", "render_split", "CHECKPOINT", "BEST", "CHECKPOINT_FORMAT"]

CHECKPOINT = "checkpoint.pt"
BEST = "best.pt"
CHECKPOINT_FORMAT = "ompl-belief/train-checkpoint@1"

#: Arguments a resumed run must share with the checkpoint (``epochs``, ``patience``,
#: ``progress`` and ``workers`` may change).
_RESUME_KEYS = ("batch_size", "lr", "lr_drop_epoch", "lr_after", "grid", "config", "seed",
                "limit_train", "limit_val", "label_min_radius", "train_split", "val_split",
                "family", "dataset_digest", "encoding_version")


def dataset_identity(root: str, splits: Sequence[str], family: Optional[str] = None) -> dict:
    """Identity of the data a run used: per subset its params digest, examples and shard hashes.

    Returns
    -------
    dict
        ``{"format", "subsets": {"<split>/<family>": {"params_digest", "examples", "shards",
        "shards_sha256"}}, "counts": {split: examples}, "digest"}``; ``digest`` is the SHA-256
        of the canonical JSON of ``subsets`` (changes whenever a used shard changes).
    """
    from ..dataset.format import read_manifest

    manifest = read_manifest(root)
    subsets = {}
    counts = {}
    for key, entry in sorted(manifest.get("subsets", {}).items()):
        if entry["split"] not in splits or (family is not None and entry["family"] != family):
            continue
        shards = sorted(entry["shards"], key=lambda s: s["start"])
        examples = int(sum(s["examples"] for s in shards))
        subsets[key] = {
            "params_digest": entry.get("params_digest"),
            "examples": examples,
            "shards": len(shards),
            "shards_sha256": hashlib.sha256(
                "\n".join(s["sha256"] for s in shards).encode()).hexdigest(),
        }
        counts[entry["split"]] = counts.get(entry["split"], 0) + examples
    digest = hashlib.sha256(json.dumps(subsets, sort_keys=True).encode()).hexdigest()
    return {"format": manifest.get("format"), "root": os.path.basename(os.path.abspath(root)),
            "subsets": subsets, "counts": counts, "digest": digest}


def render_split(root: str, split: str, grid, family=None, limit=None, label_min_radius=0.0,
                 workers: int = 0, progress: bool = False, desc: str = None,
                 channels=CHANNELS):
    """Render a split once into memory.

    Returns
    -------
    X : float32 tensor (n, C, N1, N2)
        O/T/I (or O/T/I/A, see ``channels``) inputs.
    Y : uint8 tensor (n, 1, N1, N2)
        0/1 labels.
    records : list of dict
        The stored records (for path-coverage metrics).
    """
    from torch.utils.data import DataLoader, Subset

    from ..dataset.torch_dataset import BeliefPathDataset

    ds = BeliefPathDataset(root, split, shape=grid, family=family, cache=False,
                           label_min_radius=label_min_radius, channels=channels)
    n = len(ds) if limit is None else min(len(ds), int(limit))
    if n == 0:
        raise ValueError(f"split {split!r} of {root} has no examples")
    X = torch.empty((n, len(ds.channels)) + tuple(grid), dtype=torch.float32)
    Y = torch.empty((n, 1) + tuple(grid), dtype=torch.uint8)
    loader = DataLoader(Subset(ds, range(n)), batch_size=64, shuffle=False,
                        num_workers=int(workers))
    it = loader
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(loader, desc=desc or f"render {split}", unit="batch", leave=False)
    s = 0
    for xb, yb in it:
        X[s:s + xb.shape[0]] = xb
        Y[s:s + yb.shape[0]] = yb.to(torch.uint8)
        s += xb.shape[0]
    return X, Y, ds.records[:n]


def _epoch_generator(seed: int, epoch: int) -> torch.Generator:
    word = np.random.SeedSequence([int(seed), int(epoch)]).generate_state(2, dtype=np.uint32)
    g = torch.Generator()
    g.manual_seed(int(word[0]) << 32 | int(word[1]))
    return g


def _rng_state() -> dict:
    np_state = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "numpy": [np_state[0], torch.from_numpy(np_state[1].astype(np.int64)), int(np_state[2]),
                  int(np_state[3]), float(np_state[4])],
        "python": random.getstate(),
    }


def _set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state((n[0], n[1].numpy().astype(np.uint32), n[2], n[3], n[4]))
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))


def _val_loss(model, X, Y, batch_size=128) -> float:
    model.eval()
    total = 0.0
    with torch.inference_mode():
        for s in range(0, X.shape[0], batch_size):
            z = model(X[s:s + batch_size])
            total += float(nn.functional.binary_cross_entropy_with_logits(
                z, Y[s:s + batch_size].float(), reduction="sum").double())
    return total / float(Y.numel())


def _plot(history, path, best_epoch):
    """Loss-curve PNG (a ``Figure`` on the Agg canvas, as in :mod:`ompl_belief.plotting`:
    no pyplot state, safe in any backend or thread)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    e = [h["epoch"] for h in history]
    fig = Figure(figsize=(6, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(e, [h["train_loss"] for h in history], label="train")
    ax.plot(e, [h["val_loss"] for h in history], label="validation")
    if best_epoch:
        ax.axvline(best_epoch, color="0.6", ls="--", lw=1, label=f"best (epoch {best_epoch})")
    ax.set_xlabel("epoch")
    ax.set_ylabel("BCE (nats / pixel)")
    ax.set_yscale("log")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    atomic_write_bytes(path, buf.getvalue())


def _write_json(path, obj):
    text = json.dumps(obj, indent=1, sort_keys=True, allow_nan=True) + "\n"
    atomic_write_bytes(path, text.encode("utf-8"))


def train(data_root: str, out_dir: str, *, epochs: int, batch_size: int = 32, lr: float = 1e-4,
          lr_drop_epoch: int = 100, lr_after: float = 1e-5, grid: Sequence[int] = (64, 64),
          config: UNetConfig = UNetConfig(), seed: int = 1, resume: bool = True,
          workers: int = 0, progress: bool = True, device: str = "cpu",
          limit_train: Optional[int] = None, limit_val: Optional[int] = None,
          patience: int = 20, threads: Optional[int] = None, label_min_radius: float = 0.0,
          train_split: str = "train", val_split: str = "val", family: Optional[str] = None,
          ) -> dict:
    """Train the U-Net on ``data_root`` and write the run to ``out_dir``.

    Parameters
    ----------
    data_root : str
        Dataset directory (``ompl-belief/dataset@1``) with ``train_split`` and ``val_split``.
    out_dir : str
        Run directory (created): ``checkpoint.pt``, ``best.pt``, ``metrics.json``,
        ``loss_curve.png``.
    epochs : int
        Total number of epochs of the run (a resumed run continues up to it).
    batch_size : int, default 32
    lr, lr_after : float
        Adam learning rate for epochs ``1 .. lr_drop_epoch`` and after.
    lr_drop_epoch : int, default 100
    grid : (N1, N2), default (64, 64)
        Render resolution; must be divisible by ``2**config.depth``.
    config : UNetConfig
        Architecture; ``in_channels=4`` trains on O/T/I/A (the information weight of every
        example as an input channel, one model for several alphas), 3 on O/T/I.
    seed : int
        Seeds the initialisation and the per-epoch shuffles.
    resume : bool, default True
        Continue from ``out_dir/checkpoint.pt`` if it exists (else start over).
    workers : int
        DataLoader worker processes for the one-off rendering.
    progress : bool
        tqdm bars (rendering, epochs with train/val loss, batches).
    device : str
        Only ``"cpu"`` is supported (exact resume relies on it).
    limit_train, limit_val : int, optional
        Use only the first examples of each split.
    patience : int, default 20
        Early stopping: stop after this many epochs without a lower validation loss.
    threads : int, optional
        Intra-op threads (see the module docstring); ``None``: the CPUs available.
    label_min_radius : float
        Tube label floor, see :func:`~ompl_belief.learning.encoding.label_tube`.
    train_split, val_split : str
    family : str, optional
        Restrict both splits to one scene family.

    Returns
    -------
    dict
        The content of ``metrics.json``: ``history`` (per epoch: ``epoch``, ``train_loss``,
        ``val_loss``, ``lr``, ``time_s``), ``best_epoch``, ``best_val_loss``, ``epochs_run``,
        ``stopped_early``, ``val_metrics`` (of the best weights), ``weights`` (path), ``num_params``,
        ``threads``, ``dataset``, ``args``.
    """
    if device != "cpu":
        raise ValueError(f"only device='cpu' is supported, got {device!r}")
    if int(epochs) < 1:
        raise ValueError(f"epochs must be >= 1, got {epochs}")
    if int(batch_size) < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    if not (lr > 0 and lr_after > 0):
        raise ValueError("learning rates must be positive")
    grid = check_grid(grid, config.depth)
    os.makedirs(out_dir, exist_ok=True)
    ckpt_path = os.path.join(out_dir, CHECKPOINT)
    best_path = os.path.join(out_dir, BEST)

    identity = dataset_identity(data_root, (train_split, val_split), family)
    args = {
        "data_root": os.path.abspath(data_root), "epochs": int(epochs),
        "batch_size": int(batch_size), "lr": float(lr), "lr_drop_epoch": int(lr_drop_epoch),
        "lr_after": float(lr_after), "grid": [int(grid[0]), int(grid[1])],
        "config": config.to_dict(), "seed": int(seed), "limit_train": limit_train,
        "limit_val": limit_val, "patience": int(patience), "label_min_radius": float(label_min_radius),
        "train_split": train_split, "val_split": val_split, "family": family,
        "dataset_digest": identity["digest"], "encoding_version": ENCODING_VERSION,
        "workers": int(workers),
    }

    ckpt = None
    if resume and os.path.exists(ckpt_path):
        try:
            ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - any unreadable checkpoint
            raise ValueError(f"checkpoint {ckpt_path} is unreadable ({exc}); delete it or run "
                             "with --no-resume to start over") from None
        if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{ckpt_path} is not an {CHECKPOINT_FORMAT} checkpoint; delete it "
                             "or use --no-resume")
        old = ckpt["args"]
        diff = [k for k in _RESUME_KEYS if old.get(k) != args.get(k)]
        if diff:
            detail = ", ".join(f"{k}: checkpoint {old.get(k)!r} vs now {args.get(k)!r}" for k in diff)
            raise ValueError(f"cannot resume {ckpt_path}: arguments differ ({detail}); use the "
                             "same arguments, a new --out directory or --no-resume")
    if threads is None:
        if ckpt is not None:
            threads = int(ckpt["threads"])
        else:
            try:
                threads = len(os.sched_getaffinity(0))
            except AttributeError:  # pragma: no cover - non-Linux
                threads = os.cpu_count() or 1
    threads = max(1, int(threads))
    args["threads"] = threads

    t_start = time.perf_counter()
    with num_threads(threads):
        chans = channels_for(config.in_channels)
        Xt, Yt, _ = render_split(data_root, train_split, grid, family, limit_train,
                                 label_min_radius, workers, progress, "render train", chans)
        Xv, Yv, val_records = render_split(data_root, val_split, grid, family, limit_val,
                                           label_min_radius, workers, progress, "render val", chans)
        render_s = time.perf_counter() - t_start

        torch.manual_seed(int(seed))
        model = UNet(config)
        optimizer = torch.optim.Adam(model.parameters(), lr=float(lr))
        scheduler = torch.optim.lr_scheduler.MultiStepLR(
            optimizer, milestones=[int(lr_drop_epoch)], gamma=float(lr_after) / float(lr))
        loss_fn = nn.BCEWithLogitsLoss()
        history = []
        best_epoch, best_val, best_state = 0, math.inf, None
        start_epoch = 0
        stopped_early = False
        if ckpt is not None:
            model.load_state_dict(ckpt["model"])
            optimizer.load_state_dict(ckpt["optimizer"])
            scheduler.load_state_dict(ckpt["scheduler"])
            _set_rng_state(ckpt["rng"])
            history = list(ckpt["history"])
            start_epoch = int(ckpt["epoch"])
            best_epoch = int(ckpt["best"]["epoch"])
            best_val = float(ckpt["best"]["val_loss"])
            best_state = ckpt["best"]["state"]
            stopped_early = bool(ckpt.get("stopped_early", False))

        recipe = {
            "loss": "BCEWithLogitsLoss (mean over pixels)", "optimizer": "Adam",
            "batch_size": int(batch_size), "lr": float(lr), "lr_drop_epoch": int(lr_drop_epoch),
            "lr_after": float(lr_after), "patience": int(patience), "seed": int(seed),
            "epochs": int(epochs), "threads": threads, "label_min_radius": float(label_min_radius),
            "train_examples": int(Xt.shape[0]), "val_examples": int(Xv.shape[0]),
            "train_split": train_split, "val_split": val_split, "family": family,
        }
        n = Xt.shape[0]
        n_batches = -(-n // int(batch_size))
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=int(epochs), initial=min(start_epoch, int(epochs)), desc="epochs",
                       unit="epoch")
        try:
            epoch = start_epoch
            while epoch < int(epochs) and not stopped_early:
                epoch += 1
                t0 = time.perf_counter()
                lr_now = float(optimizer.param_groups[0]["lr"])
                perm = torch.randperm(n, generator=_epoch_generator(seed, epoch))
                model.train()
                total = 0.0
                inner = range(n_batches)
                if progress:
                    from tqdm.auto import tqdm

                    inner = tqdm(inner, desc=f"epoch {epoch}", unit="batch", leave=False)
                for b in inner:
                    idx = perm[b * batch_size:(b + 1) * batch_size]
                    xb, yb = Xt[idx], Yt[idx].float()
                    optimizer.zero_grad(set_to_none=True)
                    loss = loss_fn(model(xb), yb)
                    loss.backward()
                    optimizer.step()
                    total += float(loss.detach().double()) * idx.numel()
                train_loss = total / n
                val_loss = _val_loss(model, Xv, Yv)
                scheduler.step()
                improved = val_loss < best_val
                if improved:
                    best_epoch, best_val = epoch, val_loss
                    best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
                    save_weights(best_path, model, grid=grid, dataset=identity,
                                 recipe=dict(recipe, best_epoch=best_epoch, epochs_run=epoch),
                                 metrics={"val_bce": best_val}, state_dict=best_state)
                history.append({"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss,
                                "lr": lr_now, "time_s": time.perf_counter() - t0})
                stopped_early = epoch - best_epoch >= int(patience)
                atomic_torch_save({
                    "format": CHECKPOINT_FORMAT, "epoch": epoch, "model": model.state_dict(),
                    "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
                    "rng": _rng_state(), "history": history,
                    "best": {"epoch": best_epoch, "val_loss": best_val, "state": best_state},
                    "args": args, "threads": threads, "stopped_early": stopped_early,
                }, ckpt_path)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(train=f"{train_loss:.4f}", val=f"{val_loss:.4f}",
                                    best=f"{best_val:.4f}@{best_epoch}", lr=f"{lr_now:.0e}")
        finally:
            if bar is not None:
                bar.close()

        # Final: evaluate the best weights on the validation split and write the outputs.
        from .inference import predict_images
        from .metrics import evaluate_arrays

        model.load_state_dict(best_state)
        model.eval()
        logits = predict_images(model, Xv.numpy(), batch_size=128, logits=True)
        density = torch.sigmoid(torch.from_numpy(logits)).numpy()
        val_metrics = evaluate_arrays(
            density, Yv[:, 0].numpy().astype(np.float32), [r["means"] for r in val_records],
            [(r["scene"]["world_lo"], r["scene"]["world_hi"]) for r in val_records],
            0.5, logits=logits)
        val_metrics = {f"val_{k}" if k not in ("n", "threshold") else k: v
                       for k, v in val_metrics.items()}
        val_metrics["val_bce_training"] = best_val
        epoch_times = [h["time_s"] for h in history]
        save_weights(best_path, model, grid=grid, dataset=identity,
                     recipe=dict(recipe, best_epoch=best_epoch, epochs_run=len(history),
                                 stopped_early=stopped_early),
                     metrics=val_metrics, state_dict=best_state)
        summary = {
            "history": history, "best_epoch": best_epoch, "best_val_loss": best_val,
            "epochs_run": len(history), "stopped_early": stopped_early,
            "val_metrics": val_metrics, "weights": os.path.abspath(best_path),
            "num_params": model.num_params, "threads": threads, "dataset": identity,
            "args": args, "render_s": render_s,
            "epoch_time_s_median": float(np.median(epoch_times)) if epoch_times else None,
        }
        _write_json(os.path.join(out_dir, "metrics.json"), summary)
        _plot(history, os.path.join(out_dir, "loss_curve.png"), best_epoch)
    return summary
