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


#: The overview's palette: tab20's ten saturated hues, then their ten light shades, so that
#: planners next to each other in the overview's order never share a hue family.
_OVERVIEW_COLOURS = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
    "#aec7e8", "#ffbb78", "#98df8a", "#ff9896", "#c5b0d5",
    "#c49c94", "#f7b6d2", "#c7c7c7", "#dbdb8d", "#9edae5",
)  # fmt: skip
#: Seven markers: 7 is prime to the palette's 20, so colour and marker both change from one
#: planner to the next and (colour, marker) repeats only after 140 planners.
_OVERVIEW_MARKERS = ("o", "s", "^", "D", "v", "P", "X")
#: The success axis spans at least this much (a cluster at 1.00 is not blown up to noise).
SUCCESS_MIN_SPAN = 0.05
#: A panel whose successes spread over more than this is split (broken axis) at its largest
#: gap where that gap is at least as wide as the cluster above it: see :func:`_success_split`.
SUCCESS_BREAK_SPREAD = 0.25
#: The overview's panels: width and height in inches.
_PANEL = (4.2, 3.2)


class _Marker(TypedDict):
    color: str
    marker: str
    markerfacecolor: str
    markeredgecolor: str


def overview_styles(labels: list[str]) -> dict[str, _Marker]:
    """One (colour, marker) per label, in order, no two alike: colour ``k`` of
    :data:`_OVERVIEW_COLOURS` (mod 20) and marker ``k`` of :data:`_OVERVIEW_MARKERS` (mod 7)
    for the ``k``-th label, unique for 140 labels; from the 141st on, hollow markers (the
    pair then differs in fill), unique for 280."""
    styles: dict[str, _Marker] = {}
    for k, label in enumerate(labels):
        colour = _OVERVIEW_COLOURS[k % len(_OVERVIEW_COLOURS)]
        hollow = (k // (len(_OVERVIEW_COLOURS) * len(_OVERVIEW_MARKERS))) % 2 == 1
        styles[label] = {
            "color": colour,
            "marker": _OVERVIEW_MARKERS[k % len(_OVERVIEW_MARKERS)],
            "markerfacecolor": "white" if hollow else colour,
            "markeredgecolor": colour if hollow else "0.25",
        }
    return styles


def _success_split(values: list[float]) -> float | None:
    """Where a panel's success axis breaks, or None: the largest gap between consecutive
    successes (the lowest of equal gaps) splits them into a cluster above and outliers below;
    the axis breaks there when the successes spread over more than
    :data:`SUCCESS_BREAK_SPREAD`, the cluster holds at least two planners and the gap is at
    least as wide as the cluster (at least :data:`SUCCESS_MIN_SPAN`): on one axis the cluster
    would get less than half its height. Returns the lowest success of the cluster."""
    v = sorted(values)
    if len(v) < 3 or v[-1] - v[0] <= SUCCESS_BREAK_SPREAD:
        return None
    gaps = np.diff(v)
    i = int(np.argmax(gaps))
    cluster = v[i + 1 :]
    if len(cluster) < 2 or gaps[i] < max(cluster[-1] - cluster[0], SUCCESS_MIN_SPAN):
        return None
    return cluster[0]


def _success_limits(values: list[float]) -> tuple[float, float]:
    """The success axis over ``values``: their range, at least :data:`SUCCESS_MIN_SPAN` wide
    (widened evenly about its middle, within [0, 1]), with a 6% margin either side."""
    low, high = min(values), max(values)
    widen = max(0.0, SUCCESS_MIN_SPAN - (high - low)) / 2
    low, high = low - widen, high + widen
    low, high = (0.0, SUCCESS_MIN_SPAN) if low < 0 else (low, high)
    low, high = (1.0 - SUCCESS_MIN_SPAN, 1.0) if high > 1 else (low, high)
    pad = 0.06 * (high - low)
    return low - pad, high + pad


def _success_ticks(ax: Axes, limits: tuple[float, float], bins: int) -> None:
    """At most ``bins + 1`` ticks at round rates within ``limits`` and [0, 1], all with the
    decimals the step between them needs."""
    from matplotlib.ticker import FixedFormatter, FixedLocator, MaxNLocator

    low, high = max(limits[0], 0.0), min(limits[1], 1.0)
    ticks = MaxNLocator(nbins=bins, steps=[1, 2, 5, 10]).tick_values(low, high)
    ticks = [t for t in ticks if low - 1e-9 <= t <= high + 1e-9]
    step = ticks[1] - ticks[0] if len(ticks) > 1 else 0.1
    decimals = max(1, math.ceil(-math.log10(step) - 1e-9))
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_major_formatter(FixedFormatter([f"{t:.{decimals}f}" for t in ticks]))
    ax.set_ylim(*limits)


def _log_ticks(low: float, high: float, most: int = 6) -> list[float]:
    """Tick values within [low, high] for a log axis, 2 to ``most`` of them: decades, else
    1-3, 1-2-5 or 1…9 times a decade (the sparsest of these giving three ticks; decades
    thinned to ``most``), else round values on a linear step (an axis within a decade's
    fraction)."""
    from matplotlib.ticker import MaxNLocator

    first, last = math.floor(math.log10(low)), math.ceil(math.log10(high))
    found: list[float] = []
    for mantissas in ((1,), (1, 3), (1, 2, 5), (1, 2, 3, 4, 5, 6, 7, 8, 9)):
        values = [float(f"{m}e{d}") for d in range(first, last + 1) for m in mantissas]
        inside = [v for v in values if low <= v <= high]
        if len(inside) >= 2:
            found = inside
        if len(inside) >= 3:
            break
    if len(found) > most:
        found = found[:: -(-len(found) // most)]
    if len(found) >= 2:
        return found
    linear = MaxNLocator(nbins=3, steps=[1, 2, 5, 10]).tick_values(low, high)
    return [float(f"{v:.6g}") for v in linear if low <= v <= high and v > 0]


def _time_axis(ax: Axes, times: list[float]) -> None:
    """A log time axis over ``times`` (ms) with a margin, labelled at :func:`_log_ticks` in
    plain numbers; minor ticks (gridlines) unlabelled."""
    from matplotlib.ticker import FixedFormatter, FixedLocator, LogLocator, NullFormatter

    low, high = min(times), max(times)
    margin = max((high / low) ** 0.06, 1.25)
    low, high = low / margin, high * margin
    ax.set_xscale("log")
    ax.set_xlim(low, high)
    ticks = _log_ticks(low, high)
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.xaxis.set_major_formatter(FixedFormatter([f"{t:g}" for t in ticks]))
    ax.xaxis.set_minor_locator(LogLocator(subs="auto", numticks=40))
    ax.xaxis.set_minor_formatter(NullFormatter())


def _break_marks(upper: Axes, lower: Axes) -> None:
    """The diagonal marks of a broken axis, on both spines where the two parts meet."""
    for ax, y in ((upper, 0), (lower, 1)):
        (line,) = ax.plot(
            [0, 1], [y, y], transform=ax.transAxes, marker=[(-1, -0.5), (1, 0.5)],
            markersize=10, linestyle="none", color="k", markeredgecolor="k",
            markeredgewidth=1, clip_on=False,
        )  # fmt: skip
        line.set_gid("break")


def _legend_columns(labels: list[str], width_in: float) -> int:
    """How many legend columns of ``labels`` fit ``width_in`` inches (small font: about
    0.075 in a character, 0.6 in for the marker and the spacing)."""
    longest = max(len(label) for label in labels)
    columns = max(1, min(len(labels), int((width_in - 0.3) / (0.6 + 0.075 * longest))))
    rows = -(-len(labels) // columns)
    return -(-len(labels) // rows)


def overview_figure(board: Leaderboard) -> Figure | None:
    """The figure of :func:`plot_overview`; None without entries. Panels carry their gid:
    ``overview-<i>``, or ``overview-<i>-cluster`` and ``overview-<i>-outliers`` for a
    broken axis (the outliers part a quarter of the panel's height, below)."""
    sections = [s for s in board.sections if s.entries]
    if not sections:
        return None
    from matplotlib.figure import Figure

    order = overview_order(board)
    styles = overview_styles(order)
    points = []
    for section in sections:
        drawn = []
        for e in section.entries:
            t = e.time_median.value * 1e3
            if math.isfinite(t) and t > 0 and math.isfinite(e.success.value):
                drawn.append((e.label, t, float(e.success.value)))
        points.append(drawn)
    shown = {label for drawn in points for label, _, _ in drawn}
    legend = [label for label in order if label in shown]
    columns = min(3, len(sections))
    rows = -(-len(sections) // columns)
    width = _PANEL[0] * columns + 0.4
    ncols = _legend_columns([_plain(label) for label in legend] or ["x"], width)
    legend_rows = -(-len(legend) // ncols)
    fig = Figure(figsize=(width, _PANEL[1] * rows + 0.6 + 0.2 * legend_rows), layout="constrained")
    grid = fig.add_gridspec(rows, columns)
    handles: dict[str, Line2D] = {}
    for i, (section, drawn) in enumerate(zip(sections, points, strict=True)):
        cell = grid[i // columns, i % columns]
        successes = [s for _, _, s in drawn]
        split = _success_split(successes) if drawn else None
        # Every cell in two parts, so that constrained layout sizes all panels alike.
        parts = cell.subgridspec(2, 1, height_ratios=(3, 1))
        if split is None:
            axes = [fig.add_subplot(parts[:, 0], gid=f"overview-{i}")]
            groups = [successes]
        else:
            top = fig.add_subplot(parts[0], gid=f"overview-{i}-cluster")
            axes = [top, fig.add_subplot(parts[1], sharex=top, gid=f"overview-{i}-outliers")]
            groups = [[s for s in successes if s >= split], [s for s in successes if s < split]]
        for ax in axes:
            for label, t, success in drawn:
                (point,) = ax.plot(
                    [t], [success], linestyle="none", markersize=6, alpha=0.9,
                    markeredgewidth=0.5, label=label, **styles[label],
                )  # fmt: skip
                handles.setdefault(label, point)
            ax.grid(alpha=0.3, which="major")
            ax.grid(alpha=0.12, which="minor", axis="x")
        if drawn:
            _time_axis(axes[0], [t for _, t, _ in drawn])
            for ax, group, bins in zip(axes, groups, (4, 1), strict=False):
                _success_ticks(ax, _success_limits(group), bins)
        if split is not None:
            axes[0].spines["bottom"].set_visible(False)
            axes[1].spines["top"].set_visible(False)
            axes[0].tick_params(axis="x", which="both", bottom=False, labelbottom=False)
            _break_marks(axes[0], axes[1])
        axes[0].set_title(_plain(section.title), fontsize="medium")
        axes[-1].set_xlabel("median planning time (ms, log scale)")
        axes[0].set_ylabel("success rate")
    if legend:
        fig.legend(
            [handles[label] for label in legend],
            [_plain(label) for label in legend],
            loc="outside lower center",
            ncols=ncols,
            fontsize="small",
        )
    fig.suptitle("success rate against median planning time, per suite")
    return fig


def plot_overview(board: Leaderboard) -> bytes | None:
    """Success rate against median planning time (log scale), one panel per section with
    entries, one (colour, marker) per planner across panels (:func:`overview_styles`, in
    :func:`.model.overview_order`), the legend below the panels (the title above them); None
    without entries.

    Each panel's success axis spans its successes (at least :data:`SUCCESS_MIN_SPAN`, with a
    margin), not 0 to 1; where a few planners sit far below the rest (:func:`_success_split`)
    the axis is broken in two, sharing the time axis: the cluster above (three quarters of
    the panel) and the outliers below, with break marks between. The time axis is labelled
    at a few round values (:func:`_log_ticks`), minor ticks unlabelled, so its labels do not
    overlap however narrow its range."""
    fig = overview_figure(board)
    return None if fig is None else _svg(fig)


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
