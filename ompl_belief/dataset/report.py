"""``dataset stats`` and ``dataset show``: summary numbers and a Fig. 3-style rendering."""

from __future__ import annotations

import os
from typing import Optional, Sequence

import numpy as np

from ..belief import chi2_quantile, ellipse_axes
from ..learning.encoding import GRID_DEFAULT
from .format import DatasetError, read_manifest
from .generate import _summary_from_shards
from .loader import load_records, render_record

__all__ = ["stats", "format_stats", "show"]


def stats(root: str) -> dict:
    """Summary of a dataset (verifies every shard hash on the way).

    Returns
    -------
    dict
        ``format``, ``generator``, ``counts`` ({split: {family: examples}}), ``examples``,
        ``failures``, ``bytes`` (all shard files), ``bytes_per_example`` and ``subsets``: per
        ``"<split>/<family>"`` the parameters and the summary (scenes, examples, failures and
        reasons, cost/length/info-gain (nats)/waypoints/plan-time (s) statistics, bytes).
    """
    manifest = read_manifest(root)
    subsets = {}
    examples = failures = nbytes = 0
    for key in sorted(manifest.get("subsets", {})):
        entry = manifest["subsets"][key]
        summary, _ = _summary_from_shards(root, entry)
        stored = entry.get("summary", {})
        for k in ("wall_time_s", "executor", "workers"):
            if k in stored:
                summary[k] = stored[k]
        summary["wall_time_total_s"] = entry.get("wall_time_total_s")
        summary["n_scenes_requested"] = entry.get("n_scenes")
        summary["complete"] = sum(sh["stop"] - sh["start"] for sh in entry["shards"]) == entry.get("n_scenes")
        subsets[key] = {"params": entry["params"], "summary": summary}
        examples += summary["examples"]
        failures += summary["failures"]
        nbytes += summary["bytes"]
    return {
        "root": os.path.abspath(root),
        "format": manifest["format"],
        "generator": manifest.get("generator"),
        "counts": manifest.get("counts", {}),
        "examples": examples,
        "failures": failures,
        "bytes": nbytes,
        "bytes_per_example": (nbytes / examples) if examples else None,
        "subsets": subsets,
    }


def format_stats(s: dict) -> str:
    """Human-readable text of :func:`stats`."""
    lines = [f"{s['root']}: {s['format']}, generator {s['generator'].get('package')} "
             f"{s['generator'].get('version')} (encoding v{s['generator'].get('encoding_version')})"]
    bpe = s["bytes_per_example"]
    lines.append(f"  {s['examples']} examples, {s['failures']} failures, {s['bytes'] / 1e6:.2f} MB"
                 + (f" ({bpe:.0f} bytes/example)" if bpe else ""))
    for key, sub in s["subsets"].items():
        m, p = sub["summary"], sub["params"]
        state = "complete" if m["complete"] else f"INCOMPLETE ({m['scenes']}/{m['n_scenes_requested']} scenes)"
        lines.append(f"  {key}: {m['examples']} examples / {m['scenes']} scenes, {m['failures']} "
                     f"failures ({100 * m['failure_rate']:.1f} %), {state}; seed {p['seed']}, "
                     f"{p['planner']} node budget {p['node_budget']}")
        if m["failure_reasons"]:
            lines.append("    failures: " + ", ".join(f"{r}: {n}" for r, n in m["failure_reasons"].items()))
        if m["cost"]:
            c, L, g, t = m["cost"], m["length"], m["info_gain_nats"], m["plan_time_s"]
            lines.append(f"    cost mean {c['mean']:.4f} (std {c['std']:.4f}, min {c['min']:.4f}, "
                         f"median {c['median']:.4f}, max {c['max']:.4f}); length mean {L['mean']:.4f}; "
                         f"info gain mean {g['mean']:.3f} nats; waypoints mean {m['waypoints']['mean']:.1f}")
            wall = m.get("wall_time_total_s")
            lines.append(f"    plan time mean {t['mean']:.2f} s (total {m['plan_time_total_s']:.0f} s CPU"
                         + (f", {wall:.0f} s wall over all runs" if wall else "") + ")"
                         + (f", {m['time_limited']} hit the time limit" if m["time_limited"] else ""))
    return "\n".join(lines)


def show(root: str, index: int, out_png: str, shape: Sequence[int] = GRID_DEFAULT,
         split: Optional[str] = None, family: Optional[str] = None) -> str:
    """Render O, T, I and L of one example plus its path over the obstacles to a PNG.

    Parameters
    ----------
    root : str
        Dataset directory.
    index : int
        Position among the selected examples (``split``/``family`` filters; all subsets in key
        order by default), not the scene index.
    out_png : str
        Output file (matplotlib Agg backend).
    shape : (N1, N2)
        Render resolution.

    Returns
    -------
    str
        ``out_png``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle as CirclePatch
    from matplotlib.patches import Ellipse, Polygon, Rectangle

    records = load_records(root, split, family)
    if not -len(records) <= index < len(records):
        raise DatasetError(f"index {index} out of range: the selection holds {len(records)} examples")
    rec = records[index]
    x, y = render_record(rec, shape)
    sc = rec["scene"]
    lo, hi = sc["world_lo"], sc["world_hi"]
    extent = (lo[0], hi[0], lo[1], hi[1])
    fig, axes = plt.subplots(1, 5, figsize=(17, 3.8))
    panels = [("O: obstacles", x[0], "gray_r"), ("T: distance to target", x[1], "viridis"),
              ("I: distance to start", x[2], "viridis"), ("L: label (tube)", y, "magma")]
    for ax, (title, img, cmap) in zip(axes, panels):
        im = ax.imshow(img.T, origin="lower", extent=extent, cmap=cmap, interpolation="nearest")
        ax.set_title(title)
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    ax = axes[4]
    for kind, r, V in sc["obstacles"]:
        if kind == 1:
            ax.add_patch(CirclePatch(V[0], r, color="0.35"))
        else:
            ax.add_patch(Polygon(V, closed=True, color="0.35"))
    tl, th = sc["target_lo"], sc["target_hi"]
    ax.add_patch(Rectangle(tl, th[0] - tl[0], th[1] - tl[1], fill=False, ec="tab:green", lw=2))
    chi2 = chi2_quantile(sc["confidence"])
    major, minor, ang = ellipse_axes(rec["covs"], chi2)
    for m, a, b, t in zip(rec["means"], major, minor, ang):
        ax.add_patch(Ellipse(m, 2 * a, 2 * b, angle=np.degrees(t), fill=False, ec="tab:blue", lw=0.8))
    ax.plot(rec["means"][:, 0], rec["means"][:, 1], "-o", color="tab:red", ms=2.5, lw=1.2)
    ax.plot(*sc["start_mean"], "k*", ms=9)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_title(f"path: cost {rec['cost']:.3f}, {len(rec['means'])} waypoints")
    for a in axes[:4]:
        a.set_xlabel("x (axis 0)")
        a.set_ylabel("y (axis 1)")
    fig.suptitle(f"{rec['split']}/{rec['family']} scene {rec['index']} "
                 f"(seed {rec['scene_seed']}), {shape[0]}x{shape[1]}")
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(out_png)), exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png
