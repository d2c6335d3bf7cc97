"""The leaderboard's plots, as SVG bytes (matplotlib without pyplot: no global state, no
display): per section, success and accuracy with their intervals, the ECDF of planning time,
planning time against what preparing each map cost (where some entry prepares maps), and
learners' training curves where the database holds them. Untrained runs (and runs that do not
apply to the suite) are not drawn."""

from __future__ import annotations

import contextlib
import io
import math
import warnings
from collections.abc import Iterator
from typing import TYPE_CHECKING, TypedDict

import numpy as np
import pandas as pd

from gridbench.leaderboard.model import Leaderboard, Section, overview_order
from gridbench.safe_text import printable

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

#: Points per ECDF or training curve; longer curves are drawn through this many of their
#: quantiles (ECDF) or evenly spaced logged steps (training): enough for a 10-inch plot, and it
#: keeps the self-contained index.html of 20+ planners light.
ECDF_POINTS = 200

#: The training curves drawn first, where a learner logs them (the DQN and Neural A* trainers).
TRAINING_METRICS = ("success", "eval_success", "hmean", "accuracy", "loss")
PLOT_NAMES = ("intervals", "time-ecdf", "preparation", "training")
#: The overview plot of the whole board, relative to the output folder.
OVERVIEW_PLOT = "plots/overview.svg"
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def _plain(label: str) -> str:
    """A label that matplotlib draws as typed (``$`` would start mathtext), its control and
    bidi characters as visible escapes; an empty label, or one starting with ``_`` (which
    matplotlib leaves out of legends), is shown too."""
    text = printable(label).replace("$", r"\$")
    if not text:
        return "(no name)"
    return f" {text}" if text.startswith("_") else text


class _Style(TypedDict):
    color: str
    linestyle: str


def _style(k: int) -> _Style:
    return {"color": f"C{k % 10}", "linestyle": ("-", "--", ":", "-.")[(k // 10) % 4]}


def _svg(fig: Figure) -> bytes:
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


def _symlog_axis(ax: Axes, axis: str, values: list[float]) -> None:
    """A log axis that also shows 0 (entries without the figure): symmetric log, linear below
    the smallest positive value's decade."""
    positive = [v for v in values if v > 0]
    if not positive:
        getattr(ax, f"set_{axis}lim")(-1.0, 1.0)
        return
    linthresh = 10.0 ** math.floor(math.log10(min(positive)))
    getattr(ax, f"set_{axis}scale")("symlog", linthresh=linthresh, linscale=0.5)
    getattr(ax, f"set_{axis}lim")(-0.2 * linthresh, max(positive) * 3)


def plot_preparation(section: Section) -> bytes | None:
    """Median planning time against preparation time per map and against index size per map
    (both medians per map, :func:`.model.preparation_costs`; 0 for an entry that prepares
    nothing, on a symmetric log axis), undominated entries highlighted and labelled; None where
    no entry of the section prepares a map."""
    entries = [e for e in section.entries if math.isfinite(e.time_median.value)]
    if not any(e.prepares for e in entries):
        return None
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 5), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    panels = (
        (lambda e: e.prepare_s or 0.0, "preparation per map (s, median; 0: none)"),
        (lambda e: e.index_bytes or 0.0, "index per map (bytes, median; 0: none)"),
    )
    times = [e.time_median.value * 1e3 for e in entries]
    for ax, (value, xlabel) in zip(axes, panels, strict=True):
        xs = [float(value(e)) for e in entries]
        for e, x, t in zip(entries, xs, times, strict=True):
            if e.undominated:
                style = {"marker": "*", "markersize": 14, "color": "C3", "zorder": 3}
                text = {"color": "black", "fontweight": "bold", "fontsize": "small"}
            else:
                style = {"marker": "o", "markersize": 6, "color": "0.6", "zorder": 2}
                text = {"color": "0.45", "fontsize": "x-small"}
            ax.plot([x], [t], linestyle="none", markeredgecolor="black", **style)
            ax.annotate(_plain(e.label), (x, t), xytext=(6, 4), textcoords="offset points", **text)
        _symlog_axis(ax, "x", xs)
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3, which="both")
    positive = [t for t in times if t > 0]
    if positive and len(positive) == len(times):
        axes[0].set_yscale("log")
    axes[0].margins(y=0.12)
    axes[0].set_ylabel("median planning time (ms, log scale)")
    fig.suptitle(_plain(f"{section.title}: planning time against preparation (★ undominated)"))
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
    # At most three panels: the success and quality curves learners log first, then the rest.
    preferred = [c for c in TRAINING_METRICS if c in metrics]
    metrics = (preferred + [c for c in metrics if c not in preferred])[:3]
    if not metrics:
        return None
    fig = Figure(figsize=(5 * min(len(metrics), 3), 4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(metrics)))
    for k, e in enumerate(section.entries):
        rows = curves[curves["run_id"] == e.run_id].sort_values("step")
        if rows.empty:
            continue
        if len(rows) > ECDF_POINTS:
            rows = rows.iloc[
                np.unique(np.linspace(0, len(rows) - 1, ECDF_POINTS).round().astype(int))
            ]
        for ax, metric in zip(axes, metrics, strict=True):
            ax.plot(rows["step"], rows[metric], label=_plain(e.label), **_style(k))
    for ax, metric in zip(axes, metrics, strict=True):
        ax.set_xlabel("training step")
        ax.set_title(_plain(str(metric)))
        ax.grid(alpha=0.3)
    axes[-1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.suptitle(_plain(f"{section.title}: training"))
    return _svg(fig)


def plot_overview(board: Leaderboard) -> bytes | None:
    """Success rate against median planning time (log scale), one panel per section with
    entries, one colour and marker per planner across panels; None without entries."""
    sections = [s for s in board.sections if s.entries]
    if not sections:
        return None
    from matplotlib.figure import Figure

    styles = {label: k for k, label in enumerate(overview_order(board))}
    columns = min(3, len(sections))
    rows = -(-len(sections) // columns)
    fig = Figure(figsize=(4.2 * columns + 2.5, 3.2 * rows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, columns, squeeze=False)).ravel()
    handles: dict[str, Line2D] = {}
    for ax, section in zip(axes, sections, strict=False):
        for e in section.entries:
            t = e.time_median.value * 1e3
            if not (math.isfinite(t) and t > 0 and math.isfinite(e.success.value)):
                continue
            k = styles[e.label]
            (point,) = ax.plot(
                [t], [e.success.value], linestyle="none", color=f"C{k % 10}",
                marker=_MARKERS[(k // 10) % len(_MARKERS)], markersize=6, alpha=0.85,
            )  # fmt: skip
            handles.setdefault(e.label, point)
        ax.set_xscale("log")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3, which="both")
        ax.set_title(_plain(section.title), fontsize="medium")
        ax.set_xlabel("median planning time (ms, log scale)")
        ax.set_ylabel("success rate")
    for ax in axes[len(sections) :]:
        ax.set_visible(False)
    ordered = sorted(handles, key=styles.__getitem__)
    fig.legend(
        [handles[label] for label in ordered],
        [_plain(label) for label in ordered],
        loc="outside right upper",
        fontsize="small",
    )
    fig.suptitle("success rate against median planning time, per suite")
    return _svg(fig)


def make_plots(section: Section) -> dict[str, bytes]:
    """Every plot of ``section`` by name (none for a section of untrained runs only)."""
    if not section.entries:
        return {}
    with _missing_glyphs_drawn_as_boxes():
        plots = {"intervals": plot_intervals(section), "time-ecdf": plot_time_ecdf(section)}
        preparation = plot_preparation(section)
        training = plot_training(section)
    if preparation is not None:
        plots["preparation"] = preparation
    if training is not None:
        plots["training"] = training
    return plots


def make_overview(board: Leaderboard) -> bytes | None:
    """:func:`plot_overview`, as :func:`make_plots` draws a section's plots."""
    with _missing_glyphs_drawn_as_boxes():
        return plot_overview(board)


@contextlib.contextmanager
def _missing_glyphs_drawn_as_boxes() -> Iterator[None]:
    """A planner name with characters DejaVu Sans lacks is drawn with boxes, not an error."""
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message=r"Glyph \d+ .* missing from", category=UserWarning
        )
        yield


def plot_file(section: Section, name: str) -> str:
    """Where plot ``name`` of ``section`` goes, relative to the output folder."""
    return f"plots/{section.slug}-{name}.svg"
