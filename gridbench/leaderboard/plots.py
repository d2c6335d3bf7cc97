"""The leaderboard's plots, as SVG bytes (matplotlib without pyplot: no global state, no
display): per section, success and accuracy with their intervals, the ECDF of planning time, and
learners' training curves where the database holds them. Untrained runs are not drawn."""

from __future__ import annotations

import io
import math
import warnings
from typing import Any

import numpy as np
import pandas as pd

from gridbench.leaderboard.model import Section

#: Points per ECDF curve; longer curves are drawn through this many of their quantiles.
ECDF_POINTS = 500

PLOT_NAMES = ("intervals", "time-ecdf", "training")


def _plain(label: str) -> str:
    """A label that matplotlib draws as typed (``$`` would start mathtext)."""
    return label.replace("$", r"\$")


def _style(k: int) -> dict[str, Any]:
    return {"color": f"C{k % 10}", "linestyle": ("-", "--", ":", "-.")[(k // 10) % 4]}


def _svg(fig: Any) -> bytes:
    import matplotlib

    buf = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": "gridbench", "svg.fonttype": "none"}):
        fig.savefig(buf, format="svg", metadata={"Date": None}, bbox_inches="tight")
    return buf.getvalue()


def plot_intervals(section: Section) -> bytes:
    """Success rate and accuracy per entry, with their 95% intervals."""
    from matplotlib.figure import Figure

    entries = section.entries
    fig = Figure(figsize=(10, 1.2 + 0.35 * len(entries)), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    ys = np.arange(len(entries))[::-1]
    for ax, attr, title in zip(
        axes, ("success", "accuracy"), ("success rate", "accuracy"), strict=True
    ):
        for k, (e, y) in enumerate(zip(entries, ys, strict=True)):
            est = getattr(e, attr)
            if est.n == 0 or math.isnan(est.value):
                continue
            err = [[max(est.value - est.low, 0.0)], [max(est.high - est.value, 0.0)]]
            ax.errorbar([est.value], [y], xerr=err, fmt="o", capsize=3, color=_style(k)["color"])
        ax.set_title(f"{title} (95% CI)")
        ax.grid(axis="x", alpha=0.3)
        lows = [getattr(e, attr).low for e in entries if getattr(e, attr).n]
        highs = [getattr(e, attr).high for e in entries if getattr(e, attr).n]
        if lows and np.isfinite(lows + highs).all():
            # Rates live in [0, 1]: no axis past 1 when everything is near it.
            pad = max(0.005, 0.05 * (max(highs) - min(lows)))
            ax.set_xlim(max(0.0, min(lows) - pad), min(1.0, max(highs)) + pad)
    axes[0].set_yticks(ys, [_plain(e.label) for e in entries])
    axes[0].set_ylim(-0.6, len(entries) - 0.4)
    fig.suptitle(_plain(section.title))
    return _svg(fig)


def plot_time_ecdf(section: Section) -> bytes:
    """The ECDF of planning time per entry, log scale."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 5), layout="constrained")
    ax = fig.subplots()
    drawn = 0
    for k, e in enumerate(section.entries):
        t = section.times.get(e.label, np.empty(0))
        t = np.sort(t[np.isfinite(t) & (t > 0)]) * 1e3
        if t.size == 0:
            continue
        if t.size > ECDF_POINTS:
            probs = np.linspace(0.0, 1.0, ECDF_POINTS)
            x, y = np.quantile(t, probs), probs
        else:
            x, y = t, np.arange(1, t.size + 1) / t.size
        ax.step(x, y, where="post", label=_plain(e.label), **_style(k))
        drawn += 1
    if drawn:
        ax.set_xscale("log")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    ax.set_xlabel("planning time per query (ms, log scale)")
    ax.set_ylabel("fraction of queries")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.set_title(_plain(f"{section.title}: planning time ECDF"))
    return _svg(fig)


def plot_training(section: Section) -> bytes | None:
    """Learners' training curves (the ``training`` table), one panel per logged metric."""
    curves = section.curves
    if curves is None or curves.empty:
        return None
    from matplotlib.figure import Figure

    numeric = [
        c
        for c in curves.columns
        if c not in ("run_id", "step") and pd.api.types.is_numeric_dtype(curves[c])
    ]
    metrics = [c for c in numeric if c != "wall_s"] or numeric
    if not metrics:
        return None
    fig = Figure(figsize=(5 * min(len(metrics), 3), 4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(metrics)))
    for k, e in enumerate(section.entries):
        rows = curves[curves["run_id"] == e.run_id].sort_values("step")
        if rows.empty:
            continue
        for ax, metric in zip(axes, metrics, strict=True):
            ax.plot(rows["step"], rows[metric], label=_plain(e.label), **_style(k))
    for ax, metric in zip(axes, metrics, strict=True):
        ax.set_xlabel("training step")
        ax.set_title(_plain(str(metric)))
        ax.grid(alpha=0.3)
    axes[-1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.suptitle(_plain(f"{section.title}: training"))
    return _svg(fig)


def make_plots(section: Section) -> dict[str, bytes]:
    """Every plot of ``section`` by name (none for a section of untrained runs only)."""
    if not section.entries:
        return {}
    with warnings.catch_warnings():
        # A planner name with characters DejaVu Sans lacks is drawn with boxes, not an error.
        warnings.filterwarnings(
            "ignore", message=r"Glyph \d+ .* missing from", category=UserWarning
        )
        plots = {"intervals": plot_intervals(section), "time-ecdf": plot_time_ecdf(section)}
        training = plot_training(section)
    if training is not None:
        plots["training"] = training
    return plots


def plot_file(section: Section, name: str) -> str:
    """Where plot ``name`` of ``section`` goes, relative to the output folder."""
    return f"plots/{section.slug}-{name}.svg"
