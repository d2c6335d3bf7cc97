"""The leaderboard's tables: one model (:class:`Table` of :class:`Cell`) for every table, built
here from a :class:`~gridbench.leaderboard.model.Section` and rendered as Markdown here (README.md)
and as HTML in :mod:`gridbench.leaderboard.html`."""

from __future__ import annotations

import html
import itertools
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from gridbench.leaderboard.model import (
    COUNTERS,
    Comparison,
    Entry,
    Leaderboard,
    Section,
    best_on_success,
    overview_order,
    trained_on_name,
)
from gridbench.leaderboard.plots import OVERVIEW_PLOT, plot_file
from gridbench.safe_text import printable
from gridbench.stats import Estimate

INTRO = """\
Every interval is a 95% percentile-bootstrap interval over the suite's scenarios ({n_boot} \
resamples, seed {seed}). Accuracy is optimum / path cost under the suite's moves, over successful \
queries; planning time is over all queries. Ranking, one criterion at a time: by success rate \
first; the best entry and every entry whose rate lies within the best's 95% interval form a \
group, the best of the rest and those within its interval the next, and so on. Accuracy orders \
each group the same way, then median planning time; entries still together after time share a \
rank. Each tie is judged against the best of its group, never passed from one entry to the next, \
so the ranking is one order without cycles: an entry ranked above another is ahead on the first \
criterion whose groups separate them. Comparisons are paired on the same scenarios: success by \
McNemar's exact test, accuracy and time by a paired bootstrap; "significant" means at the 5% \
level for that one comparison (no correction for the number of comparisons, so about one in \
twenty true ties may read as significant). Effects: success and accuracy as A − B, time as B's \
time ÷ A's time (above 1: A is faster)."""

UNTRAINED_NOTE = (
    "These learned planners have no weights for this suite's map distribution: their queries are "
    "recorded as untrained, not as failures, and they are not ranked or compared. The command "
    "beside each trains them."
)
NOT_APPLICABLE_HEADING = "Does not apply to this suite"
NOT_APPLICABLE_NOTE = (
    "These planners do not apply to this suite (its movement model or its kind of map), for the "
    "reason beside each: their queries are recorded as not applicable, not as failures, and they "
    "are not ranked or compared. Training would not change that."
)
#: The mark of an undominated entry in the ranking's "undominated" column.
UNDOMINATED_MARK = "★"
UNDOMINATED_NOTE = (
    f"{UNDOMINATED_MARK} undominated: no other entry of this suite is at least as good on "
    "success rate, accuracy, median planning time, preparation per map, index per map and "
    "training time, and better on one of them (point estimates; higher success and accuracy "
    "are better, lower times and sizes; a missing preparation, index or training figure counts "
    "as 0, an undefined accuracy or planning time as the worst; figures within a relative 1e-9 "
    "of each other are level). summary.csv's undominated column says the same."
)
PREPARATION_NOTE = (
    "Preparation and index: what a planner's per-map prepare() cost before its queries (its "
    "time, and the index size it reports), per map the median over the nodes that prepared it, "
    "then the median over the suite's maps; failed preparations are left out (their queries "
    "count as failures); empty where the planner prepares nothing. Planning time does not "
    "include it."
)


@dataclass(frozen=True)
class Cell:
    """A table cell: its text, and for numeric columns the value it sorts by."""

    text: str
    value: float | None = None
    #: False for text gridbench formats itself (numbers): Markdown shows it as it is.
    escape: bool = True
    #: The best of its column (the overview marks the planners ranked first).
    best: bool = False


@dataclass(frozen=True)
class Table:
    headers: list[str]
    numeric: list[bool]
    rows: list[list[Cell]]
    name: str = ""
    #: Headers from an input (suite titles): Markdown escapes them as it escapes cells.
    escape_headers: bool = False


def _num(x: float, fmt: str) -> str:
    return "n/a" if x is None or math.isnan(x) else fmt.format(x)


def _interval(est: Estimate, fmt: str, scale: float = 1.0) -> Cell:
    if est.n == 0 or math.isnan(est.value):
        return Cell("n/a", None)
    v, lo, hi = (est.value * scale, est.low * scale, est.high * scale)
    return Cell(f"{fmt.format(v)} [{_num(lo, fmt)}, {_num(hi, fmt)}]", v, escape=False)


def figures(x: float | None, digits: int = 3) -> str:
    """``x`` to ``digits`` significant figures, trailing zeros kept and thousands separated:
    ``1.00``, ``0.0189``, ``32,200``; ``n/a`` where it is undefined."""
    if x is None or not math.isfinite(x):
        return "n/a"
    if x == 0:
        return f"{0:.{digits - 1}f}"
    rounded = round(x, digits - 1 - math.floor(math.log10(abs(x))))
    decimals = max(0, digits - 1 - math.floor(math.log10(abs(rounded))))
    return f"{rounded:,.{decimals}f}"


def rate(x: float | None) -> str:
    """A rate in [0, 1] to three significant figures, with more where a rate below 1 would
    read 1.00 (0.9995 is ``0.9995``: one failure in 2 000 stays visible)."""
    for digits in range(3, 8):
        text = figures(x, digits)
        if x is None or not math.isfinite(x) or x >= 1 or float(text) < 1:
            return text
    return text


def _absent(est: Estimate) -> bool:
    """No value, or a counter that is zero on every query: one the planner does not have."""
    return est.n == 0 or math.isnan(est.value) or (est.value == 0 and est.high == 0)


def _value(est: Estimate, scale: float = 1.0, fmt: Callable[[float], str] = figures) -> Cell:
    """A statistic to three significant figures (its interval is in the intervals table)."""
    if est.n == 0 or math.isnan(est.value):
        return Cell("n/a", None)
    return Cell(fmt(est.value * scale), est.value * scale, escape=False)


def _with_interval(
    est: Estimate, scale: float = 1.0, fmt: Callable[[float], str] = figures
) -> Cell:
    """A statistic and its 95% interval, each to three significant figures."""
    if est.n == 0 or math.isnan(est.value):
        return Cell("n/a", None)
    v, lo, hi = (est.value * scale, est.low * scale, est.high * scale)
    return Cell(f"{fmt(v)} [{fmt(lo)}, {fmt(hi)}]", v, escape=False)


def _counter(est: Estimate, interval: bool = False) -> Cell:
    """A counter's mean per query; n/a where the planner does not count it (zero everywhere)."""
    if _absent(est):
        return Cell("n/a", None)
    return _with_interval(est) if interval else _value(est)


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


def duration_text(seconds: float | None) -> str:
    """A duration to three significant figures in a readable unit: ``48.2 µs``, ``3.10 ms``,
    ``12.0 s``, ``4.5 min``; ``-`` where there is none."""
    if seconds is None or not math.isfinite(seconds):
        return "-"
    if seconds >= 3600:
        return f"{figures(seconds / 3600)} h"
    if seconds >= 60:
        return f"{figures(seconds / 60)} min"
    for scale, unit in ((1e-6, "µs"), (1e-3, "ms")):
        text = figures(seconds / scale)
        if float(text.replace(",", "")) < 1000:
            return f"{text} {unit}"
    return f"{figures(seconds)} s"


def size_text(size: float | None) -> str:
    """A size in bytes, readably (decimal units, two or three significant figures): ``512 B``,
    ``77.0 kB``, ``3.3 MB``; ``-`` where there is none."""
    if size is None or not math.isfinite(size):
        return "-"
    if size < 1000:
        return f"{size:.0f} B"
    for unit in ("kB", "MB", "GB", "TB", "PB"):
        size /= 1000
        text = f"{size:.2g}" if size < 10 else f"{size:.3g}"
        if float(text) < 1000 or unit == "PB":
            return f"{text} {unit}"
    return f"{size:.3g} PB"  # not reached


def _trained(e: Entry) -> bool:
    return e.train_steps is not None or e.train_time_s is not None


#: The ranking's column of what learners were trained on (:func:`trained_on_text`).
TRAINED_ON_HEADER = "trained on"
#: What :func:`trained_on_text` adds to the training suite's name, by ``Entry.in_distribution``.
SAME_DISTRIBUTION = "same"
OFF_DISTRIBUTION = "off"
#: What a learner's "trained on" cell says where its run records nothing.
UNKNOWN_TRAINING = "unknown"
TRAINED_ON_NOTE = (
    "Trained on: the suite whose map distribution the learner's weights were trained on, as "
    "its weights record it; (same): this suite draws its maps and queries from that "
    "distribution (the same generator, size, parameters, distance and step limits, whatever "
    "its seed and count; for weights trained on map files, the same suite); (off): from "
    "another one; unknown: the weights record nothing of their training (or the run was "
    "stored before gridbench recorded it)."
)


def trained_on_text(e: Entry) -> str:
    """What a learned entry was trained on: ``random_8x8 (same)`` (its distribution),
    ``random_8x8 (off)``, the suite alone where it is not known whether this is
    its distribution, :data:`UNKNOWN_TRAINING` where nothing is recorded; "" for an entry that
    is not a learner (``Entry.learned``)."""
    if not e.learned:
        return ""
    name = trained_on_name(e.trained_on)
    if not name:
        return UNKNOWN_TRAINING
    if e.in_distribution is None:
        return name
    return f"{name} ({SAME_DISTRIBUTION if e.in_distribution else OFF_DISTRIBUTION})"


def shows_trained_on(section: Section) -> bool:
    """Whether the ranking has a "trained on" column: some learner's run records what it was
    trained on (the other learners then show :data:`UNKNOWN_TRAINING`). Where none does (runs
    stored before gridbench recorded it, weights that record nothing), the column would say
    only "unknown" and is left out: the ranking stays as wide as it was."""
    return any(e.learned and trained_on_name(e.trained_on) for e in section.entries)


def _shows_config(section: Section) -> bool:
    """Whether the config column says anything: some entry has a configuration of its own."""
    return any(e.config != "{}" for e in section.entries)


def _shows_queries(section: Section) -> bool:
    """Whether the queries column says anything: some run has not planned every scenario
    (the section's header line gives the count)."""
    return any(not e.complete or e.queries != section.distinct for e in section.entries)


def _name_cells(section: Section, e: Entry) -> list[Cell]:
    """The planner (and its config, where configs differ from the defaults): the entry's label
    where the config column is left out, so that two runs of one planner stay apart."""
    if _shows_config(section):
        return [Cell(e.planner), Cell(e.config)]
    return [Cell(e.label)]


#: The mark beside the time columns of a section whose scenarios' planners were not all timed
#: on the same node (:attr:`.model.Timing.unpaired`); :func:`timing_note` explains it.
UNPAIRED_MARK = "†"


def _unpaired(section: Section) -> bool:
    return section.timing is not None and section.timing.unpaired


def _time_headers(section: Section, suffix: str = "") -> list[str]:
    mark = f" {UNPAIRED_MARK}" if _unpaired(section) else ""
    return [f"time median ms{suffix}{mark}", f"time p95 ms{suffix}{mark}"]


def _plural(n: int, word: str) -> str:
    return f"{n:,} {word}{'' if n == 1 else 'es' if word.endswith('s') else 's'}"


def timing_text(section: Section) -> str:
    """Where the section's planning times come from, for its header line: ``timed on 1 node``,
    ``timed on 2 nodes (1 hardware class)``."""
    t = section.timing
    if t is None or not t.nodes:
        return "no planning times"
    text = f"timed on {_plural(t.node_count, 'node')}"
    return text if t.node_count == 1 else f"{text} ({_plural(t.classes, 'hardware class')})"


def timing_note(section: Section) -> str:
    """What the time columns and comparisons of a section timed on several nodes rest on
    ("" for one node): every scenario's planners on one node, or the mark's explanation."""
    t = section.timing
    if t is None or t.node_count <= 1:
        return ""
    where = f"{_plural(t.node_count, 'node')} of {_plural(t.classes, 'hardware class')}"
    if not t.pairs:
        return f"Planning times come from {where} (see Provenance)."
    if not t.unpaired:
        return (
            f"Planning times come from {where} (see Provenance); every scenario's planners were "
            f"timed on the same node, so all {t.pairs:,} scenario pairs of the time comparisons "
            "are paired on one node."
        )
    crossed = t.pairs - t.same_node
    classes = f", {t.cross_class:,} of them on different hardware classes" if t.cross_class else ""
    return (
        f"{UNPAIRED_MARK} Planning times come from {where} and not every scenario's planners "
        f"were timed on the same node: {crossed:,} of {t.pairs:,} scenario pairs crossed "
        f"nodes{classes}. Medians and p95 (and the ranking's time criterion) compare those "
        "nodes as well as the planners; the time comparisons use only the "
        f"{t.same_node:,} pairs timed on the same node."
    )


#: The ranking's preparation columns (:func:`shows_preparation`).
PREPARATION_HEADERS = ("preparation / map", "index / map")
UNDOMINATED_HEADER = "undominated"


def shows_preparation(section: Section) -> bool:
    """Whether the ranking has preparation columns: some entry prepared a map."""
    return any(e.prepares for e in section.entries)


def _preparation_cells(e: Entry) -> list[Cell]:
    """An entry's preparation time and index size per map (``-`` where it has none)."""
    return [
        Cell(duration_text(e.prepare_s), e.prepare_s, escape=False),
        Cell(size_text(e.index_bytes), e.index_bytes, escape=False),
    ]


def _undominated_cell(e: Entry) -> Cell:
    if e.undominated:
        return Cell(UNDOMINATED_MARK, 1.0, escape=False, best=True)
    return Cell("", 0.0)


def ranking_table(section: Section) -> Table:
    """The ranking of one section: one row per entry, each statistic to three significant
    figures, only the columns that carry information (intervals: :func:`intervals_table`);
    the costs beside planning time (preparation and index per map where some entry prepares,
    training where some entry trained), then the undominated mark (:data:`UNDOMINATED_NOTE`)."""
    training = any(_trained(e) for e in section.entries)
    learned = shows_trained_on(section)
    preparation = shows_preparation(section)
    config, queries = _shows_config(section), _shows_queries(section)
    headers = ["rank", "planner"] + ["config"] * config + ["queries"] * queries
    headers += ["success", "accuracy", *_time_headers(section)]
    headers += list(PREPARATION_HEADERS) * preparation
    headers += ["training"] * training + [TRAINED_ON_HEADER] * learned + [UNDOMINATED_HEADER]
    headers += [COUNTERS[c] for c in section.counters] + ["failures"]
    numeric = [True, False] + [False] * config + [True] * queries + [True] * 4
    numeric += [True] * (2 * preparation + training) + [False] * learned + [True]
    numeric += [True] * len(section.counters) + [False]
    rows = []
    for e in section.entries:
        row = [Cell(str(e.rank), e.rank), *_name_cells(section, e)]
        row += [Cell(e.queries_text(), e.queries)] * queries
        row += [_value(e.success, fmt=rate), _value(e.accuracy, fmt=rate)]
        row += [_value(e.time_median, 1e3), _value(e.time_p95, 1e3)]
        if preparation:
            row += _preparation_cells(e)
        if training:
            # Sorted by training time, or steps where a run logged no time.
            value = e.train_time_s if e.train_time_s is not None else e.train_steps
            row.append(Cell(training_text(e.train_steps, e.train_time_s), value, escape=False))
        if learned:
            row.append(Cell(trained_on_text(e)))
        row.append(_undominated_cell(e))
        row += [_counter(e.counters[c]) for c in section.counters]
        failures = ", ".join(f"{k}: {v}" for k, v in e.failures.items()) or "-"
        rows.append([*row, Cell(failures)])
    return Table(headers, numeric, rows, "ranking")


def intervals_table(section: Section) -> Table:
    """Every statistic of the ranking with its 95% interval (folded away under the ranking)."""
    config = _shows_config(section)
    headers = ["planner"] + ["config"] * config
    headers += ["success [95% CI]", "accuracy [95% CI]"]
    headers += _time_headers(section, " [95% CI]")
    headers += [f"{COUNTERS[c]} [95% CI]" for c in section.counters]
    numeric = [False] + [False] * config + [True] * (4 + len(section.counters))
    rows = [
        [
            *_name_cells(section, e),
            _with_interval(e.success, fmt=rate),
            _with_interval(e.accuracy, fmt=rate),
            _with_interval(e.time_median, 1e3),
            _with_interval(e.time_p95, 1e3),
            *(_counter(e.counters[c], interval=True) for c in section.counters),
        ]
        for e in section.entries
    ]
    return Table(headers, numeric, rows, "intervals")


OVERVIEW_NOTE = (
    "Each cell: success rate · median planning time of the planner on that suite (intervals, "
    "accuracy and the rest in the suite's section); bold: ranked first there; —: not trained "
    "for that suite; ∅: does not apply to that suite; blank: not run there; †: the suite's "
    "planners were not all timed on the same nodes (see its section). Rows in order of suites "
    "won (ranked first there, ties included), most first; then of mean rank (rank ÷ planners "
    "ranked, over the suites a planner is ranked on), lowest first; then of name. A column "
    "names the suite's movement model unless all of that suite's runs are 4-connected, and "
    "its seed, scenario count or hash where that suite's runs differ in them."
)
#: What stands in the overview for a learned planner that is not trained for the suite.
UNTRAINED_CELL = "—"
#: What stands in the overview for a planner that does not apply to the suite.
NOT_APPLICABLE_CELL = "∅"


def overview_table(board: Leaderboard) -> Table:
    """Planners as rows, sections as columns: each cell the success rate and median planning
    time of the planner's entry there (bold where it is ranked first), ``—`` where it is not
    trained for the section's suite, blank where it did not run."""
    rows = []
    for label in overview_order(board):
        row = [Cell(label)]
        for s in board.sections:
            entry = next((e for e in s.entries if e.label == label), None)
            if entry is not None:
                text = f"{rate(entry.success.value)} · {_ms(entry.time_median.value)}"
                text += f" {UNPAIRED_MARK}" if _unpaired(s) else ""
                row.append(Cell(text, entry.success.value, escape=False, best=entry.rank == 1))
            elif any(u.label == label for u in s.untrained):
                row.append(Cell(UNTRAINED_CELL, None, escape=False))
            elif any(u.label == label for u in s.not_applicable):
                row.append(Cell(NOT_APPLICABLE_CELL, None, escape=False))
            else:
                row.append(Cell("", None))
        rows.append(row)
    headers = ["planner"] + [s.title for s in board.sections]
    numeric = [False] + [True] * len(board.sections)
    return Table(headers, numeric, rows, "overview", escape_headers=True)


GENERALISATION_HEADING = "Trained on → evaluated on"
#: What marks a cell of the "trained on -> evaluated on" table, by ``in_distribution``.
SAME_MARK, OFF_MARK = "same", "off"
GENERALISATION_NOTE = (
    "Learned planners evaluated on suites other than the one their weights were trained on "
    "(the generalisation question of the learned-planner papers): one row per set of weights, "
    "one column per suite it was evaluated on; each cell its success rate there with its 95% "
    f"interval. {SAME_MARK}, in bold: the suite draws from the training distribution; "
    f"{OFF_MARK}: from another one; no mark: not known. Shown because some learner was "
    "evaluated off its training distribution; its rank and the rest are in the suite's section."
)


def generalisation_table(board: Leaderboard) -> Table:
    """The "trained on -> evaluated on" table (``Leaderboard.generalisation``): learners'
    weights as rows (planner and training suite), the sections they were evaluated on as
    columns, each cell the success rate with its interval and whether the section draws from
    the training distribution (bold where it does); blank where the weights did not run."""
    rows = board.generalisation
    titles = [s.title for s in board.sections if any(s.title in r.cells for r in rows)]
    table_rows = []
    for r in rows:
        row = [Cell(r.title), Cell(r.trained_on)]
        for title in titles:
            cell = r.cells.get(title)
            if cell is None:
                row.append(Cell("", None))
                continue
            text = _with_interval(cell.success, fmt=rate).text
            if cell.in_distribution is not None:
                text += f" · {SAME_MARK if cell.in_distribution else OFF_MARK}"
            value = cell.success.value if cell.success.n else None
            row.append(Cell(text, value, escape=False, best=cell.in_distribution is True))
        table_rows.append(row)
    headers = ["planner", "trained on", *titles]
    numeric = [False, False] + [True] * len(titles)
    return Table(headers, numeric, table_rows, "generalisation", escape_headers=True)


#: Names a headline lists before "and N more".
HEADLINE_NAMES = 3


def _ms(seconds: float) -> str:
    """A time in seconds as milliseconds, three significant figures."""
    return f"{figures(seconds * 1e3)} ms" if math.isfinite(seconds) else "no time"


def _undefined_last(x: float) -> float:
    return math.inf if math.isnan(x) else x


def _names(labels: list[str], esc: Callable[[str], str]) -> str:
    shown = ", ".join(esc(label) for label in labels[:HEADLINE_NAMES])
    more = len(labels) - HEADLINE_NAMES
    return f"{shown} and {more} more" if more > 0 else shown


def headline(section: Section, esc: Callable[[str], str]) -> str:
    """One line on a section: who is best on success (the ranking's first group), the fastest
    of them, and the entries that fail most often; names and statuses (stored text) through
    ``esc``. Only for a section with entries."""
    entries = section.entries
    best = sorted(best_on_success(entries), key=lambda e: e.rank)
    low, high = (rate(f(e.success.value for e in best)) for f in (min, max))
    shown = low if low == high else f"{low}–{high}"
    fastest = min(best, key=lambda e: (_undefined_last(e.time_median.value), e.rank))
    parts = [
        f"Best on success ({shown}): {_names([e.label for e in best], esc)}",
        f"fastest of them: {esc(fastest.label)}, {_ms(fastest.time_median.value)} median",
    ]
    failing = sorted(
        (e for e in entries if e.failures), key=lambda e: (-sum(e.failures.values()), e.rank)
    )
    if failing:
        worst = [
            f"{esc(e.label)} {sum(e.failures.values())} of {e.queries} "
            f"({esc(max(e.failures, key=e.failures.__getitem__))})"
            for e in failing[:HEADLINE_NAMES]
        ]
        parts.append("most failures: " + ", ".join(worst))
    else:
        parts.append("no failures")
    return " · ".join(parts) + "."


SEARCH_NOTE = (
    "Search efficiency against {reference} (the metrics of Neural A*, Yonetani et al. 2021), "
    "on the scenarios both planned: Opt = share of queries with a path as short as the "
    "reference's; Exp = mean of max(0, 1 − E / E_ref) over queries (E = nodes expanded; 0 without "
    "a path); Hmean = their harmonic mean; E / E_ref = the unfloored mean ratio (above 1: more "
    "expansions than the reference). Expansions are each planner's own count (see its docs)."
)


def search_table(section: Section) -> Table:
    """The search-efficiency table of a section (``Section.search``)."""
    assert section.search is not None
    headers = ["planner", "paired", "Opt [95% CI]", "Exp [95% CI]", "Hmean [95% CI]"]
    headers += ["E / E_ref [95% CI]"]
    rows = [
        [
            Cell(r.label),
            Cell(str(r.paired), r.paired),
            _interval(r.opt, "{:.3f}"),
            _interval(r.exp, "{:.3f}"),
            _interval(r.hmean, "{:.3f}"),
            _interval(r.ratio, "{:.3f}"),
        ]
        for r in section.search.rows
    ]
    return Table(headers, [False] + [True] * 5, rows, "search")


def untrained_table(section: Section) -> Table:
    """The runs of a section that are not trained for its suite, with the command to train."""
    rows = [
        [Cell(u.planner), Cell(u.config), Cell(str(u.queries), u.queries), Cell(u.command or "-")]
        for u in section.untrained
    ]
    headers = ["planner", "config", "queries", "not trained for this suite: train with"]
    return Table(headers, [False, False, True, False], rows, "untrained")


def not_applicable_table(section: Section) -> Table:
    """The runs of a section whose planner does not apply to its suite, with the reason."""
    rows = [
        [Cell(u.planner), Cell(u.config), Cell(str(u.queries), u.queries), Cell(u.reason or "-")]
        for u in section.not_applicable
    ]
    headers = ["planner", "config", "queries", "why it does not apply"]
    return Table(headers, [False, False, True, False], rows, "not-applicable")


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


def _paired(c: Comparison) -> Cell:
    """How many scenarios a comparison pairs, and for time those left out as timed on
    different nodes."""
    text = str(c.paired)
    if c.cross_node:
        text += f" ({c.cross_node} timed on different nodes: left out)"
    return Cell(text, c.paired, escape=False)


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
            _paired(c),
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
    """Where each run of the section comes from (ranked entries, then untrained runs, then
    those that do not apply)."""
    headers = ["planner", "run", "seed", "commit", "versions", "machine", "started", "finished"]
    rows = []
    for label, p in [(e.label, e.provenance) for e in section.entries] + [
        (u.label, u.provenance) for u in [*section.untrained, *section.not_applicable]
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


def nodes_table(section: Section) -> Table:
    """The nodes that timed the section's queries: each with its hardware class, how many
    results it timed and the median of their workers' calibration figures."""
    assert section.timing is not None
    headers = ["node", "hardware", "timed results", "calibration ms"]
    rows = [
        [
            Cell(n.node),
            Cell(n.hardware),
            Cell(f"{n.results:,}", n.results, escape=False),
            Cell(figures(n.calibration_s * 1e3), n.calibration_s * 1e3, escape=False)
            if math.isfinite(n.calibration_s)
            else Cell("n/a", None),
        ]
        for n in section.timing.nodes
    ]
    return Table(headers, [False, False, True, True], rows, "nodes")


#: What the nodes table says under Provenance.
NODES_NOTE = (
    "The nodes that timed these queries: a node is a host name (or $GRIDBENCH_NODE), its "
    "hardware class its CPU model and logical CPUs; calibration: the median time of a fixed "
    "pure-Python search, measured once per worker process before its first query. Results "
    "stored before gridbench recorded nodes count on their run's machine, CPU unknown."
)


def scenarios_text(s: Section) -> str:
    if s.distinct < s.scenarios:
        return f"{s.scenarios} scenarios ({s.distinct} distinct: identical ones share an id)"
    return f"{s.scenarios} scenarios"


def moves_text(s: Section) -> str:
    """The section's movement model, as its header line shows it."""
    return f"moves {s.moves}"


def planners_text(s: Section) -> str:
    if s.untrained or s.not_applicable:
        parts = [f"{len(s.entries)} planners ranked"]
        parts += [f"{len(s.untrained)} not trained for this suite"] * bool(s.untrained)
        parts += [f"{len(s.not_applicable)} not applicable to it"] * bool(s.not_applicable)
        return ", ".join(parts)
    return f"{len(s.entries)} planners"


def ranking_notes(s: Section) -> list[str]:
    """The notes under a section's ranking table: the undominated rule, and what the
    preparation and "trained on" columns hold where the table has them."""
    notes = [UNDOMINATED_NOTE] + [PREPARATION_NOTE] * shows_preparation(s)
    return notes + [TRAINED_ON_NOTE] * shows_trained_on(s)


NO_ENTRIES = "No trained planner has results on this suite yet."

_MD_SPECIAL = re.compile(r"([\\`*_\[\]|~])")


def md_escape(text: object) -> str:
    """Text from a suite or a plugin, safe in a Markdown table cell: one line, its control and
    bidi characters as visible escapes (``safe_text.printable``), markup escaped."""
    line = printable(str(text).replace("\r", " ").replace("\n", " "))
    return _MD_SPECIAL.sub(r"\\\1", html.escape(line, quote=False))


def markdown_table(table: Table) -> str:
    headers = [md_escape(h) for h in table.headers] if table.escape_headers else table.headers
    lines = ["| " + " | ".join(headers) + " |"]
    lines.append("| " + " | ".join("---:" if n else "---" for n in table.numeric) + " |")
    for row in table.rows:
        lines.append("| " + " | ".join(_markdown_cell(c) for c in row) + " |")
    return "\n".join(lines)


def _markdown_cell(cell: Cell) -> str:
    text = md_escape(cell.text) if cell.escape else cell.text
    return f"**{text}**" if cell.best and text else text


def _markdown_details(summary: str, body: list[str]) -> list[str]:
    """A folded block (GitHub renders ``<details>``; the blank lines keep Markdown inside)."""
    return [f"<details><summary>{summary}</summary>", "", *body, "", "</details>", ""]


METHODS_SUMMARY = "Methods: intervals, ranking, comparisons"
INTERVALS_SUMMARY = "95% intervals"
OVERVIEW_ALT = "success rate against median planning time, one panel per suite"


def render_markdown(board: Leaderboard) -> str:
    """README.md: the overview, then every section's headline, ranking, comparisons, plots and
    provenance."""
    lines = [
        "# gridbench leaderboard",
        "",
        f"Written by `gridbench leaderboard` from {md_escape(board.db_name)}. "
        "`make leaderboard` regenerates the reference one.",
        "",
    ]
    if board.sections:
        lines += ["## Overview", "", OVERVIEW_NOTE, "", markdown_table(overview_table(board)), ""]
        if board.overview_plot is not None:
            lines += [f"![{OVERVIEW_ALT}]({OVERVIEW_PLOT})", ""]
    if board.generalisation:
        lines += [f"## {GENERALISATION_HEADING}", "", GENERALISATION_NOTE, ""]
        lines += [markdown_table(generalisation_table(board)), ""]
    methods = INTRO.format(n_boot=board.n_boot, seed=board.seed)
    lines += _markdown_details(METHODS_SUMMARY, [methods])
    if not board.sections:
        lines.append("The database holds no results yet.")
    for s in board.sections:
        lines += [
            f"## {md_escape(s.title)}",
            "",
            *([headline(s, md_escape), ""] if s.entries else []),
            f"suite file {md_escape(s.suite_path)} · hash {md_escape(s.suite_hash)} · "
            f"seed {s.seed} · {md_escape(moves_text(s))} · {scenarios_text(s)} · "
            f"{planners_text(s)} · {md_escape(timing_text(s))}",
            "",
            "### Ranking",
            "",
        ]
        if s.entries:
            lines += [markdown_table(ranking_table(s)), ""]
            note = timing_note(s)
            lines += [md_escape(note), ""] if note else []
            for note in ranking_notes(s):
                lines += [md_escape(note), ""]
            lines += _markdown_details(INTERVALS_SUMMARY, [markdown_table(intervals_table(s))])
        else:
            lines += [NO_ENTRIES, ""]
        if s.untrained:
            lines += ["### Not trained for this suite", "", UNTRAINED_NOTE, ""]
            lines += [markdown_table(untrained_table(s)), ""]
        if s.not_applicable:
            lines += [f"### {NOT_APPLICABLE_HEADING}", "", NOT_APPLICABLE_NOTE, ""]
            lines += [markdown_table(not_applicable_table(s)), ""]
        if s.search is not None:
            note = SEARCH_NOTE.format(reference=md_escape(s.search.reference))
            lines += ["### Search efficiency", "", note, ""]
            lines += [markdown_table(search_table(s)), ""]
        if s.comparisons:
            shown, note = _markdown_comparisons(s)
            lines += ["### Paired comparisons", ""] + ([note, ""] if note else [])
            lines += [markdown_table(comparison_table(shown)), ""]
        if s.plots:
            lines += ["### Plots", ""]
            lines += [f"![{name}]({plot_file(s, name)})" for name in s.plots]
            lines += [""]
        lines += ["### Provenance", "", markdown_table(provenance_table(s)), ""]
        if s.timing is not None and s.timing.nodes:
            lines += [NODES_NOTE, "", markdown_table(nodes_table(s)), ""]
    return "\n".join(lines)
