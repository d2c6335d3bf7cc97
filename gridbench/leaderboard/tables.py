"""The leaderboard's tables: one model (:class:`Table` of :class:`Cell`) for every table, built
here from a :class:`~gridbench.leaderboard.model.Section` and rendered as Markdown here (README.md)
and as HTML in :mod:`gridbench.leaderboard.html`."""

from __future__ import annotations

import html
import itertools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from gridbench.leaderboard.model import COUNTERS, Comparison, Entry, Leaderboard, Section
from gridbench.leaderboard.plots import plot_file
from gridbench.stats import Estimate

INTRO = """\
Every interval is a 95% percentile-bootstrap interval over the suite's scenarios ({n_boot} \
resamples, seed {seed}). Accuracy is BFS optimum / path length over successful queries; planning \
time is over all queries. Ranking: by success, then accuracy, then median planning time; entries \
whose intervals overlap on all three share a rank. Comparisons are paired on the same scenarios: \
success by McNemar's exact test, accuracy and time by a paired bootstrap; "significant" means at \
the 5% level for that one comparison (no correction for the number of comparisons, so about one in \
twenty true ties may read as significant). Effects: success and accuracy as A − B, time as B's \
time ÷ A's time (above 1: A is faster)."""

UNTRAINED_NOTE = (
    "These learned planners have no weights for this suite's map distribution: their queries are "
    "recorded as untrained, not as failures, and they are not ranked or compared. The command "
    "beside each trains them."
)


@dataclass(frozen=True)
class Cell:
    """A table cell: its text, and for numeric columns the value it sorts by."""

    text: str
    value: float | None = None
    #: False for text gridbench formats itself (numbers): Markdown shows it as it is.
    escape: bool = True


@dataclass(frozen=True)
class Table:
    headers: list[str]
    numeric: list[bool]
    rows: list[list[Cell]]
    name: str = ""


def _num(x: float, fmt: str) -> str:
    return "n/a" if x is None or math.isnan(x) else fmt.format(x)


def _interval(est: Estimate, fmt: str, scale: float = 1.0) -> Cell:
    if est.n == 0 or math.isnan(est.value):
        return Cell("n/a", None)
    v, lo, hi = (est.value * scale, est.low * scale, est.high * scale)
    return Cell(f"{fmt.format(v)} [{_num(lo, fmt)}, {_num(hi, fmt)}]", v, escape=False)


def _count_fmt(est: Estimate) -> str:
    return "{:.2f}" if abs(est.high if not math.isnan(est.high) else 0) < 100 else "{:,.0f}"


def training_text(steps: int | None, time_s: float | None) -> str:
    """What a run's training cost, in a few characters: ``"2.0 M steps, 45 min"``."""
    parts = []
    if steps is not None:
        if steps >= 1_000_000:
            parts.append(f"{steps / 1e6:.1f} M steps")
        elif steps >= 1_000:
            parts.append(f"{steps / 1e3:.1f} k steps")
        else:
            parts.append(f"{steps} steps")
    if time_s is not None:
        if time_s < 60:
            parts.append(f"{time_s:.1f} s")
        elif time_s < 3600:
            minutes = time_s / 60
            parts.append(f"{minutes:.1f} min" if minutes < 10 else f"{minutes:.0f} min")
        else:
            parts.append(f"{time_s / 3600:.1f} h")
    return ", ".join(parts) or "-"


def _trained(e: Entry) -> bool:
    return e.train_steps is not None or e.train_time_s is not None


def ranking_table(section: Section) -> Table:
    """The ranking of one section: one row per entry."""
    training = any(_trained(e) for e in section.entries)
    headers = ["rank", "planner", "config", "queries", "success [95% CI]", "accuracy [95% CI]"]
    headers += ["time median ms [95% CI]", "time p95 ms [95% CI]"]
    headers += ["training"] if training else []
    headers += [f"{COUNTERS[c]} [95% CI]" for c in section.counters]
    headers += ["failures"]
    numeric = [True, False, False, True, True, True, True, True] + [True] * training
    numeric += [True] * len(section.counters) + [False]
    rows = []
    for e in section.entries:
        queries = e.queries_text()
        row = [
            Cell(str(e.rank), e.rank),
            Cell(e.planner),
            Cell(e.config),
            Cell(queries, e.queries),
            _interval(e.success, "{:.4f}"),
            _interval(e.accuracy, "{:.4f}"),
            _interval(e.time_median, "{:.4g}", 1e3),
            _interval(e.time_p95, "{:.4g}", 1e3),
        ]
        if training:
            # Sorted by training time, or steps where a run logged no time.
            value = e.train_time_s if e.train_time_s is not None else e.train_steps
            row.append(Cell(training_text(e.train_steps, e.train_time_s), value, escape=False))
        row += [_interval(e.counters[c], _count_fmt(e.counters[c])) for c in section.counters]
        failures = ", ".join(f"{k}: {v}" for k, v in e.failures.items()) or "-"
        rows.append([*row, Cell(failures)])
    return Table(headers, numeric, rows, "ranking")


def untrained_table(section: Section) -> Table:
    """The runs of a section that are not trained for its suite, with the command to train."""
    rows = [
        [Cell(u.planner), Cell(u.config), Cell(str(u.queries), u.queries), Cell(u.command or "-")]
        for u in section.untrained
    ]
    headers = ["planner", "config", "queries", "not trained for this suite: train with"]
    return Table(headers, [False, False, True, False], rows, "untrained")


def _effect(c: Comparison) -> Cell:
    e = c.effect
    if e.n == 0 or math.isnan(e.value):
        return Cell("n/a", None)
    if c.metric in ("success", "accuracy"):
        scale, digits, unit = (100, 2, " pp") if c.metric == "success" else (1, 4, "")

        def signed(x: float) -> str:  # no "-0.00": rounding first, then + 0.0 drops the sign
            return f"{round(x * scale, digits) + 0.0:+.{digits}f}"

        text = f"{signed(e.value)}{unit} [{signed(e.low)}, {signed(e.high)}]"
        return Cell(text, e.value, False)
    return Cell(f"{e.value:#.3g}× [{e.low:#.3g}, {e.high:#.3g}]", e.value, False)


def comparison_table(comparisons: Sequence[Comparison]) -> Table:
    """Paired comparisons: one row per (pair, metric)."""
    headers = ["A", "B", "metric", "verdict", "effect [95% CI]", "test", "paired scenarios"]
    rows = [
        [
            Cell(c.a),
            Cell(c.b),
            Cell(c.metric),
            Cell(c.verdict),
            _effect(c),
            Cell(c.test, escape=False),  # gridbench's own words and numbers
            Cell(str(c.paired), c.paired),
        ]
        for c in comparisons
    ]
    return Table(headers, [False, False, False, False, True, False, True], rows, "comparisons")


#: Above this many pairs, README.md lists each planner against the next one in the ranking only.
MARKDOWN_PAIRS = 10


def _markdown_comparisons(section: Section) -> tuple[list[Comparison], str]:
    pairs = len(section.comparisons) // 3
    if pairs <= MARKDOWN_PAIRS:
        return section.comparisons, ""
    following = {a.label: b.label for a, b in itertools.pairwise(section.entries)}
    shown = [c for c in section.comparisons if following.get(c.a) == c.b]
    note = (
        f"Each planner against the next one in the ranking; all {pairs} pairs are in "
        "index.html and comparisons.csv."
    )
    return shown, note


def provenance_table(section: Section) -> Table:
    """Where each run of the section comes from (ranked entries, then untrained runs)."""
    headers = ["planner", "run", "seed", "commit", "versions", "machine", "started", "finished"]
    rows = []
    for label, p in [(e.label, e.provenance) for e in section.entries] + [
        (u.label, u.provenance) for u in section.untrained
    ]:
        versions = ", ".join(f"{k} {v}" for k, v in sorted(p["versions"].items()))
        m = p["machine"]
        machine = ", ".join(
            str(v) for v in (m.get("node"), m.get("system"), m.get("machine")) if v
        ) + (f", {m['cpus']} CPUs" if m.get("cpus") else "")
        rows.append(
            [
                Cell(label),
                Cell(str(p["run_id"]), p["run_id"]),
                Cell(str(p["seed"]), p["seed"]),
                Cell(p["git_commit"][:12] or "-"),
                Cell(versions or "-"),
                Cell(machine or "-"),
                Cell(p["started"] or "-"),
                Cell(p["finished"] or "running or stopped"),
            ]
        )
    return Table(headers, [False, True, True] + [False] * 5, rows, "provenance")


def scenarios_text(s: Section) -> str:
    if s.distinct < s.scenarios:
        return f"{s.scenarios} scenarios ({s.distinct} distinct: identical ones share an id)"
    return f"{s.scenarios} scenarios"


def moves_text(s: Section) -> str:
    """The section's movement model, as its header line shows it."""
    return f"moves {s.moves}"


def planners_text(s: Section) -> str:
    if s.untrained:
        return f"{len(s.entries)} planners ranked, {len(s.untrained)} not trained for this suite"
    return f"{len(s.entries)} planners"


NO_ENTRIES = "No trained planner has results on this suite yet."

_MD_SPECIAL = re.compile(r"([\\`*_\[\]|~])")


def md_escape(text: Any) -> str:
    """Text from a suite or a plugin, safe in a Markdown table cell."""
    escaped = html.escape(str(text), quote=False)
    return _MD_SPECIAL.sub(r"\\\1", escaped).replace("\r", " ").replace("\n", " ")


def markdown_table(table: Table) -> str:
    lines = ["| " + " | ".join(table.headers) + " |"]
    lines.append("| " + " | ".join("---:" if n else "---" for n in table.numeric) + " |")
    for row in table.rows:
        lines.append(
            "| " + " | ".join(md_escape(c.text) if c.escape else c.text for c in row) + " |"
        )
    return "\n".join(lines)


def render_markdown(board: Leaderboard) -> str:
    """README.md: every section's ranking, comparisons, plots and provenance."""
    lines = [
        "# gridbench leaderboard",
        "",
        f"Written by `gridbench leaderboard` from {md_escape(board.db_name)}. "
        "`make leaderboard` regenerates the reference one.",
        "",
        INTRO.format(n_boot=board.n_boot, seed=board.seed),
        "",
    ]
    if not board.sections:
        lines.append("The database holds no results yet.")
    for s in board.sections:
        lines += [
            f"## {md_escape(s.title)}",
            "",
            f"suite file {md_escape(s.suite_path)} · hash {md_escape(s.suite_hash)} · "
            f"seed {s.seed} · {md_escape(moves_text(s))} · {scenarios_text(s)} · "
            f"{planners_text(s)}",
            "",
            "### Ranking",
            "",
            markdown_table(ranking_table(s)) if s.entries else NO_ENTRIES,
            "",
        ]
        if s.untrained:
            lines += ["### Not trained for this suite", "", UNTRAINED_NOTE, ""]
            lines += [markdown_table(untrained_table(s)), ""]
        if s.comparisons:
            shown, note = _markdown_comparisons(s)
            lines += ["### Paired comparisons", ""] + ([note, ""] if note else [])
            lines += [markdown_table(comparison_table(shown)), ""]
        if s.plots:
            lines += ["### Plots", ""]
            lines += [f"![{name}]({plot_file(s, name)})" for name in s.plots]
            lines += [""]
        lines += ["### Provenance", "", markdown_table(provenance_table(s)), ""]
    return "\n".join(lines)
