"""The leaderboard's overview plot with 20+ planners (issue: legend over the title, colours
repeated, a 0-1 success axis with every point on its top edge, overlapping log tick labels):
one (colour, marker) per planner, the legend apart from the title and the panels, the success
axis zoomed to the data (broken where a planner is far below), readable time ticks; and the
leaderboard DOM in Chromium at the page's width."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest
from test_leaderboard import Spec, write_synthetic_db
from test_leaderboard_browser import WIDTH, DevTools, browser  # noqa: F401

from gridbench import leaderboard
from gridbench.leaderboard.model import overview_order
from gridbench.leaderboard.plots import (
    SUCCESS_MIN_SPAN,
    _log_ticks,
    _success_split,
    overview_figure,
    overview_styles,
    plot_overview,
)
from gridbench.leaderboard.tables import OVERVIEW_ALT

NAMES = [
    "greedy", "p-dqn", "astar", "bfs", "dijkstra", "jps", "theta-star", "lazy-theta",
    "dstar-lite", "ompl:RRT", "ompl:RRTConnect", "ompl:PRM", "ompl:BITstar", "ompl:FMT",
    "ompl:KPIECE1", "neural-astar", "dqn", "n-dqn", "pn-dqn", "qlearning", "random-walk",
    "wavefront",
]  # fmt: skip
#: Times over four decades, successes between 0.93 and 1.00: no break, a zoomed axis.
WIDE = {
    name: Spec(success=1.0 if k % 3 == 0 else 0.95, time_ms=float(10 ** (-1.5 + 4 * k / 21)))
    for k, name in enumerate(NAMES)
}
#: Times within less than a decade; every planner solves all but greedy (about 0.3).
NARROW = {
    name: Spec(success=0.3 if name == "greedy" else 1.0, time_ms=2.0 + 4.0 * k / 21)
    for k, name in enumerate(NAMES)
}
#: A few of them: their styles are the same as on the other panels.
FEW = {name: Spec(success=0.9, time_ms=1.0) for name in ("p-dqn", "astar", "wavefront")}


def _write_db(path: Path, scenarios: int = 40) -> Path:
    write_synthetic_db(path, WIDE, scenarios=scenarios, suite="wide", suite_hash="aa01")
    write_synthetic_db(path, NARROW, scenarios=scenarios, suite="narrow", suite_hash="aa02")
    write_synthetic_db(path, FEW, scenarios=scenarios, suite="few", suite_hash="aa03")
    return path


@pytest.fixture(scope="module")
def board(tmp_path_factory: pytest.TempPathFactory) -> leaderboard.Leaderboard:
    db = _write_db(tmp_path_factory.mktemp("overview") / "r.sqlite")
    runs, results, training = leaderboard.load(db)
    return leaderboard.build(runs, results, training, n_boot=50)


@pytest.fixture(scope="module")
def alone(tmp_path_factory: pytest.TempPathFactory) -> leaderboard.Leaderboard:
    """One suite of 22 planners: a narrow figure, a legend taller than its one panel."""
    db = tmp_path_factory.mktemp("alone") / "r.sqlite"
    write_synthetic_db(db, WIDE, scenarios=40, suite="wide", suite_hash="aa01")
    runs, results, training = leaderboard.load(db)
    return leaderboard.build(runs, results, training, n_boot=50)


def _draw(board: leaderboard.Leaderboard):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = overview_figure(board)
    assert fig is not None
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return fig, canvas.get_renderer()


@pytest.fixture(scope="module")
def drawn(board: leaderboard.Leaderboard):
    return _draw(board)


def _panels(fig) -> dict[str, object]:
    return {ax.get_gid(): ax for ax in fig.axes if (ax.get_gid() or "").startswith("overview-")}


def _section(board, suite: str) -> tuple[int, object]:
    sections = [s for s in board.sections if s.entries]
    return next((i, s) for i, s in enumerate(sections) if s.suite == suite)


def _points(ax) -> dict[str, tuple[float, float]]:
    return {
        line.get_label(): (float(line.get_xdata()[0]), float(line.get_ydata()[0]))
        for line in ax.get_lines()
        if line.get_gid() != "break"
    }


def test_every_planner_has_its_own_colour_and_marker():
    labels = [f"planner-{k}" for k in range(40)]
    styles = overview_styles(labels)
    pairs = [(s["color"], s["marker"]) for s in styles.values()]
    assert len(set(pairs)) == 40
    # Neighbours in the overview's order differ in both, and 21 planners need no colour twice
    # with the same marker: the old C8 olive pair (k and k + 10 alike in colour) is gone.
    for a, b in itertools.pairwise(pairs):
        assert a[0] != b[0] and a[1] != b[1]
    assert len({s["color"] for s in list(styles.values())[:20]}) == 20
    many = overview_styles([f"p{k}" for k in range(280)]).values()
    assert len({(s["color"], s["marker"], s["markerfacecolor"]) for s in many}) == 280


def test_styles_are_stable_across_panels_and_match_the_legend(board, drawn):
    fig, _ = drawn
    styles = overview_styles(overview_order(board))
    seen: dict[str, set] = {}
    for ax in _panels(fig).values():
        for line in ax.get_lines():
            if line.get_gid() == "break":
                continue
            seen.setdefault(line.get_label(), set()).add((line.get_color(), line.get_marker()))
    assert set(seen) == set(NAMES)
    for label, found in seen.items():
        assert found == {(styles[label]["color"], styles[label]["marker"])}, label
    (legend,) = fig.legends
    texts = [t.get_text() for t in legend.get_texts()]
    assert texts == [label for label in overview_order(board) if label in seen]
    handles = [(h.get_color(), h.get_marker()) for h in legend.legend_handles]
    assert len(set(handles)) == len(handles) == len(NAMES)


@pytest.mark.parametrize("which", ["board", "alone"])
def test_the_legend_is_apart_from_the_title_and_the_panels(which, request):
    fig, renderer = _draw(request.getfixturevalue(which))
    (legend,) = fig.legends
    box = legend.get_window_extent(renderer)
    title = fig._suptitle.get_window_extent(renderer)
    assert not box.overlaps(title)
    for gid, ax in _panels(fig).items():
        assert not box.overlaps(ax.get_tightbbox(renderer)), gid
    # Both inside the figure: nothing cut off or pushed past its edge.
    page = fig.bbox
    for b in (box, title):
        assert page.x0 <= b.x0 and b.x1 <= page.x1 and page.y0 <= b.y0 and b.y1 <= page.y1
    assert title.y0 > max(ax.get_tightbbox(renderer).y1 for ax in _panels(fig).values()) - 1


def test_the_success_axis_spans_the_data_not_zero_to_one(board, drawn):
    fig, _ = drawn
    i, section = _section(board, "wide")
    ax = _panels(fig)[f"overview-{i}"]
    successes = [e.success.value for e in section.entries]
    assert min(successes) > 0.8
    low, high = ax.get_ylim()
    span = max(max(successes) - min(successes), SUCCESS_MIN_SPAN)
    assert low <= min(successes) and max(successes) <= high  # every point shows...
    assert high - low <= 1.2 * span  # ...on an axis their range wide, plus a margin
    assert low >= min(successes) - 0.1 * span and high <= max(successes) + 0.1 * span
    ticks = [float(t.get_text()) for t in ax.get_yticklabels() if t.get_text()]
    assert len(ticks) >= 3 and all(0 <= t <= 1 for t in ticks)


def test_a_planner_far_below_breaks_the_success_axis(board, drawn):
    fig, _ = drawn
    i, section = _section(board, "narrow")
    panels = _panels(fig)
    assert f"overview-{i}" not in panels
    cluster, outliers = panels[f"overview-{i}-cluster"], panels[f"overview-{i}-outliers"]
    greedy = next(e.success.value for e in section.entries if e.label == "greedy")
    rest = [e.success.value for e in section.entries if e.label != "greedy"]
    assert greedy < 0.6 and min(rest) == 1.0
    top, bottom = cluster.get_ylim(), outliers.get_ylim()
    assert top[0] <= min(rest) <= max(rest) <= top[1] and top[0] > greedy
    assert top[1] - top[0] <= 1.2 * SUCCESS_MIN_SPAN  # the cluster is not squashed
    assert bottom[0] <= greedy <= bottom[1] < min(rest)  # and the outlier still shows
    # Stacked, the outliers below, one time axis; break marks on both parts.
    assert outliers.get_position().y1 <= cluster.get_position().y0
    assert cluster.get_shared_x_axes().joined(cluster, outliers)
    assert cluster.get_xlim() == outliers.get_xlim()
    for ax in (cluster, outliers):
        assert [line.get_gid() for line in ax.get_lines()].count("break") == 1
    assert not [t for t in cluster.get_xticklabels() if t.get_visible() and t.get_text()]
    assert _points(outliers)["greedy"][1] == pytest.approx(greedy)
    # The others' panels are not broken.
    others = [g for g in panels if g.endswith(("-cluster", "-outliers"))]
    assert others == [f"overview-{i}-cluster", f"overview-{i}-outliers"]


@pytest.mark.parametrize(
    ("values", "split"),
    [
        ([1.0, 0.99, 0.97, 0.95, 0.3], 0.95),  # one far below: broken at the cluster
        ([1.0, 0.98, 0.8, 0.78, 0.35], 0.78),  # the largest gap, the cluster 0.78-1.00
        ([1.0, 0.95, 0.9, 0.85, 0.8], None),  # spread evenly: one axis
        ([1.0, 1.0, 0.85], None),  # all within 0.25: one axis
        ([1.0, 0.2], None),  # a cluster of one: one axis
        ([0.0, 0.25, 0.5, 0.75, 1.0], None),  # no gap wider than the rest
        ([0.1, 0.12, 0.9, 1.0], 0.9),  # two clusters
    ],
)
def test_the_rule_for_a_broken_axis(values, split):
    assert _success_split(values) == split


def _labels(ax, axis: str, renderer) -> list:
    view = sorted(getattr(ax, f"get_{axis}lim")())
    ticks = getattr(ax, f"get_{axis}ticks")()
    labels = getattr(ax, f"get_{axis}ticklabels")()
    return [
        label.get_window_extent(renderer)
        for t, label in zip(ticks, labels, strict=True)
        if label.get_visible() and label.get_text() and view[0] <= t <= view[1]
    ]


def test_tick_labels_do_not_overlap_even_within_a_decade(board, drawn):
    fig, renderer = drawn
    i, _ = _section(board, "narrow")
    narrow = _panels(fig)[f"overview-{i}-outliers"]
    low, high = narrow.get_xlim()
    assert high / low < 10  # the issue's case: a log axis spanning less than a decade
    for gid, ax in _panels(fig).items():
        for axis in ("x", "y"):
            if axis == "x" and gid.endswith("-cluster"):
                continue  # the time axis is labelled below the outliers
            boxes = _labels(ax, axis, renderer)
            assert len(boxes) >= 2, (gid, axis)
            for a, b in itertools.combinations(boxes, 2):
                assert not a.overlaps(b), (gid, axis)
        minor = [t.get_text() for t in ax.get_xticklabels(minor=True)]
        assert not any(minor), gid


@pytest.mark.parametrize(
    ("low", "high"),
    [(2.0, 6.0), (1.2, 1.9), (0.004, 0.006), (0.3, 2.0), (0.01, 300.0), (1e-4, 1e6)],
)
def test_log_ticks_are_few_and_inside(low, high):
    ticks = _log_ticks(low, high)
    assert 2 <= len(ticks) <= 6
    assert all(low <= t <= high for t in ticks) and ticks == sorted(set(ticks))
    assert len({f"{t:g}" for t in ticks}) == len(ticks)  # distinct labels


def test_the_svg_is_deterministic_and_light(board):
    svg = plot_overview(board)
    assert svg is not None and svg == plot_overview(board)
    assert svg.startswith(b"<?xml") and b'id="legend_1"' in svg
    assert len(svg) < 400_000


def _rects(devtools: DevTools, selector: str) -> list[list[float]]:
    return devtools.evaluate(
        f"Array.from(document.querySelectorAll({json.dumps(selector)})).map(e => {{"
        " const r = e.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; })"
    )


def _overlap(a: list[float], b: list[float]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def test_leaderboard_dom_in_chromium(tmp_path: Path, browser: DevTools):  # noqa: F811
    db = _write_db(tmp_path / "r.sqlite", scenarios=30)
    out = tmp_path / "board"
    board = leaderboard.generate(db, out, n_boot=50)
    assert len(overview_order(board)) >= 20
    browser.call("Page.enable")
    browser.call("Runtime.enable")
    browser.call(
        "Emulation.setDeviceMetricsOverride",
        width=WIDTH,
        height=900,
        deviceScaleFactor=1,
        mobile=False,
    )
    browser.call("Page.navigate", url=(out / "index.html").as_uri())
    browser.wait_for("Page.loadEventFired")
    img = browser.evaluate(
        f"(() => {{ const i = document.querySelector('img[alt={json.dumps(OVERVIEW_ALT)}]');"
        " const r = i.getBoundingClientRect(); const p = getComputedStyle(i.parentElement);"
        " const content = i.parentElement.clientWidth - parseFloat(p.paddingLeft)"
        "  - parseFloat(p.paddingRight);"
        " return {complete: i.complete, natural: i.naturalWidth, width: r.width,"
        "  left: r.left, right: r.right, content: content,"
        "  page: document.documentElement.clientWidth,"
        "  scroll: document.documentElement.scrollWidth}; })()"
    )
    assert img["complete"] and img["natural"] > 0
    assert img["width"] <= img["content"] + 0.5 and img["right"] <= img["page"]
    assert img["scroll"] <= img["page"]  # the page does not scroll sideways
    # Shown at (nearly) its own size at this width: its small legend text stays readable.
    assert img["width"] >= 0.8 * min(img["natural"], img["content"])
    assert img["natural"] <= img["content"]

    # The plot itself, as Chromium lays out its text: legend apart from the title and the
    # panels, no two tick labels of an axis over each other.
    browser.call("Page.navigate", url=(out / "plots" / "overview.svg").as_uri())
    browser.wait_for("Page.frameStoppedLoading")
    (legend,) = _rects(browser, "#legend_1")
    titles = browser.evaluate(
        "Array.from(document.querySelectorAll('text')).filter(t => t.textContent"
        " === 'success rate against median planning time, per suite').map(t => {"
        " const r = t.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; })"
    )
    assert len(titles) == 1 and not _overlap(legend, titles[0])
    # Each panel's background and its texts (a panel's group also spans the points its clip
    # path hides: those of the other part of a broken axis).
    panels = _rects(browser, "g[id^='overview-'] > g[id^='patch_']:first-child")
    assert len(panels) == len(_rects(browser, "g[id^='overview-']")) >= 4
    panels += _rects(browser, "g[id^='overview-'] text")
    assert not [p for p in panels if _overlap(legend, p)]
    # Per axis, the box of each tick's label (all its text pieces), and the axis label's.
    parts = ":scope > g[id^='xtick_'], :scope > g[id^='ytick_'], :scope > g[id^='text_']"
    labels = browser.evaluate(
        "Array.from(document.querySelectorAll(\"g[id^='matplotlib.axis']\")).map(a =>"
        f" Array.from(a.querySelectorAll({json.dumps(parts)}))"
        "  .map(g => Array.from(g.querySelectorAll('text'))"
        "  .map(t => t.getBoundingClientRect()).filter(r => r.width > 0))"
        " .filter(rs => rs.length).map(rs => [Math.min(...rs.map(r => r.left)),"
        "  Math.min(...rs.map(r => r.top)), Math.max(...rs.map(r => r.right)),"
        "  Math.max(...rs.map(r => r.bottom))]))"
    )
    assert len(labels) >= 8 and sum(map(len, labels)) >= 3 * len(labels)
    for k, boxes in enumerate(labels):
        for a, b in itertools.combinations(boxes, 2):
            assert not _overlap(a, b), (k, a, b)
