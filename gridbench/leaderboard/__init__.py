"""The leaderboard: per-suite tables with 95% intervals, paired comparisons, a ranking, plots, and
one self-contained HTML page, all read from the results database.

``gridbench leaderboard [--db PATH] [--out leaderboard/]`` writes into ``out``::

    README.md        the tables in Markdown, with the plots linked from plots/
    index.html       one static page (nothing fetched from a network): sortable tables, plots inline
    plots/overview.svg   success rate against median planning time, one panel per suite
    plots/*.svg      per suite: success and accuracy with intervals, ECDF of planning time,
                     planning time against preparation time and index size per map (where
                     some planner prepares maps: ``*-preparation.svg``), and learners' training
                     curves where the database holds them
    runs.jsonl       one line per run: its provenance (versions, commit, machine, suite hash, seed,
                     planner identity, training record)
    results/*.csv    per section, one row per (run, scenario): the results behind every number,
                     each with the node that timed it (paths stay in the database; each file
                     small enough to diff)
    failures.csv     per run, each failure status and reason with its count
    summary.csv      one row per (suite, run): every statistic with its interval
    comparisons.csv  one row per (suite, pair of planners, metric)
    .gridbench-leaderboard.json   the files above: what gridbench may replace on the next write

The folder is written whole or not at all (:mod:`.output`): into a staging folder beside it,
then moved into place, so an interrupted write leaves the old leaderboard as it was; a folder
holding files gridbench did not write is refused unless ``force`` (``--force``), and gridbench
never deletes a file it did not write.

The package, by job: :mod:`.load` reads the database through :mod:`gridbench.store`;
:mod:`.model` makes sections, entries, the ranking and the comparisons; :mod:`.tables` (Markdown),
:mod:`.html`, :mod:`.plots` and :mod:`.csv` write them; :mod:`.output` puts them in place.

What a table row is:

- A *section* is one set of scenarios: a suite name with one suite hash (the hash covers the seed,
  the maps and the budget). A suite run again with ``--seed`` (or after its file changed) is
  another set of scenarios and gets its own section, titled with what tells it apart (its
  movement model, seed or scenario count, e.g. ``random_32x32 · moves octile``; the hash where
  nothing else does: ``model.section_titles``): results of different scenario sets are never
  pooled, so every comparison stays paired.
- An *entry* is one run: one planner with one configuration and one identity (version and
  weights) on one section. The same planner with two configurations, or with retrained weights,
  gives two entries, labelled with what tells them apart.
- A run that stopped early is shown with "n of N" queries and marked incomplete; its statistics
  are over the scenarios it has, its comparisons over the scenarios both sides have.
- A run whose results are all ``untrained`` (a learned planner with no weights for the suite's
  map distribution) did not fail: it is listed under its suite as not trained, with the
  ``gridbench train`` command its results give, and is neither ranked nor compared nor drawn;
  its summary.csv row has an empty rank.
- A run whose results are all ``not-applicable`` (a planner that does not apply to the suite,
  say ``jps-plus`` on a 4-connected one) is listed the same way under "Does not apply to this
  suite", with the reason and no train command.

Statistics (see :mod:`gridbench.stats`): an entry's numbers are exactly what ``gridbench run``
prints for the same results and seed (:func:`gridbench.stats.summarize`): success rate, accuracy
(over successful queries), mean expansions, samples and rollout steps, with percentile-bootstrap
95% intervals over scenarios; planning time median and p95 over all queries with their bootstrap
intervals. The bootstrap is seeded from ``--seed``, so the same database always gives the same
page. Comparisons are paired on ``scenario_id``: success by McNemar's exact test (effect:
difference of success rates), accuracy by a paired bootstrap of the mean difference on scenarios
both solved, planning time by a paired bootstrap of the geometric mean of per-scenario time ratios.

Nodes: every result records the node that timed it (host name or ``$GRIDBENCH_NODE``, CPU model,
logical CPUs, and its worker's calibration figure; see :mod:`gridbench.execution.worker`). Each
section's header line says how many nodes and hardware classes (CPU model and logical CPUs)
timed it, and its provenance lists them. Time comparisons pair only the scenarios both entries
were timed on on the same node (the table gives, per comparison, how many it left out); where
some scenario's entries were timed on different nodes, the time columns (and the overview's
cell) carry a † and a note under the ranking says how many scenario pairs crossed nodes and
hardware classes, since medians then compare the nodes as well as the planners.
``--executor ray`` plans every planner's query for a scenario on one node, so a sweep run there
in one go crosses none.

Both pages open with an overview (planners as rows, suites as columns: success rate and median
planning time, the planners ranked first in bold, ``—`` where a learner is not trained for the
suite) and its plot; the methods and every interval are folded away (``<details>``). Each suite
opens with a headline: the best on success, the fastest of them, the most failures.

Ranking, per section, lexicographic (:func:`.model.rank`): by success; the best entry and every
entry whose success rate lies within the best's 95% interval form a group, the best of the rest
and those within its interval the next, and so on; each group is ordered by accuracy the same
way, then by median planning time. Entries still together after planning time share a rank. A
tie is judged against the best of its group, never passed on from entry to entry, so the ranking
is one order without cycles; the paired comparisons say which differences are significant.

Preparation: where a planner prepares each map before its queries (``Planner.prepare``), the
ranking and summary.csv show ``prepare_s`` and ``index_bytes``: per map the median over the
nodes that prepared it, then the median over the maps (failed preparations left out; empty for
a planner that prepares nothing). An entry is *undominated* (★ in the ranking, ``undominated``
in summary.csv) when no other entry of its section is at least as good on success, accuracy,
median planning time, ``prepare_s``, ``index_bytes`` and ``train_time_s`` and better on one
(a missing figure counts as 0; an undefined accuracy or time as the worst); per section a plot
draws planning time against preparation time and index size with them highlighted.

Training (learners): a run's training steps and wall time (stored with the run) are shown beside
planning time ("training" column; ``train_steps``, ``train_time_s`` in summary.csv). Learners
that train on each query's own map (tabular Q-learning) report ``train_steps`` and
``train_time_s`` in each result's ``info``: their means per query get columns of their own
(``*_per_query`` in summary.csv). Learning curves the store holds (one row per run and logged
step) are drawn per section.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from gridbench import stats
from gridbench.leaderboard.csv import (
    comparisons_frame,
    failures_frame,
    results_frame,
    section_results,
    summary_frame,
    write_frames,
)
from gridbench.leaderboard.html import html_table, render_html
from gridbench.leaderboard.load import load, load_preparations
from gridbench.leaderboard.model import (
    COUNTERS,
    CRITERIA,
    Comparison,
    Entry,
    Leaderboard,
    Section,
    Timing,
    Untrained,
    build,
    dominates,
    mark_undominated,
    preparation_costs,
    provenance,
    rank,
)
from gridbench.leaderboard.output import MARKER, check_protected, staged
from gridbench.leaderboard.output import check as check_output
from gridbench.leaderboard.output import inspect as inspect_output
from gridbench.leaderboard.plots import (
    OVERVIEW_PLOT,
    PLOT_NAMES,
    make_overview,
    make_plots,
    plot_file,
)
from gridbench.leaderboard.tables import (
    Cell,
    Table,
    comparison_table,
    intervals_table,
    markdown_table,
    md_escape,
    nodes_table,
    not_applicable_table,
    overview_table,
    provenance_table,
    ranking_table,
    render_markdown,
    training_text,
    untrained_table,
)

__all__ = [
    "COUNTERS",
    "CRITERIA",
    "MARKER",
    "PLOT_NAMES",
    "Cell",
    "Comparison",
    "Entry",
    "Leaderboard",
    "Section",
    "Table",
    "Timing",
    "Untrained",
    "build",
    "check_output",
    "comparison_table",
    "comparisons_frame",
    "failures_frame",
    "generate",
    "html_table",
    "intervals_table",
    "dominates",
    "load",
    "load_preparations",
    "make_plots",
    "mark_undominated",
    "markdown_table",
    "md_escape",
    "nodes_table",
    "not_applicable_table",
    "overview_table",
    "plot_file",
    "preparation_costs",
    "provenance",
    "provenance_table",
    "rank",
    "ranking_table",
    "render_html",
    "render_markdown",
    "results_frame",
    "section_results",
    "summary_frame",
    "training_text",
    "untrained_table",
    "write",
    "write_frames",
]


def write(
    board: Leaderboard, out: str | Path, force: bool = False, protect: Sequence[str | Path] = ()
) -> list[Path]:
    """Write the leaderboard's files into ``out``, whole or not at all (:mod:`.output`: staged
    beside it, then moved into place; a folder holding files gridbench did not write is
    refused unless ``force``; no file of ``protect``, no SQLite database and nothing but a
    regular file is ever replaced); returns their paths."""
    out = Path(out)
    with staged(out, force, protect) as folder:
        (folder / "plots").mkdir()
        written: list[Path] = []
        for s in board.sections:
            s.plots = make_plots(s)
            for name, svg in s.plots.items():
                path = folder / plot_file(s, name)
                path.write_bytes(svg)
                written.append(path)
        board.overview_plot = make_overview(board)
        if board.overview_plot is not None:
            (folder / OVERVIEW_PLOT).write_bytes(board.overview_plot)
            written.append(folder / OVERVIEW_PLOT)
        texts = {
            "README.md": render_markdown(board),
            "index.html": render_html(board),
            "runs.jsonl": "".join(
                json.dumps(provenance(run), sort_keys=True) + "\n"
                for _, run in board.runs.iterrows()
            ),
        }
        for name, text in texts.items():
            (folder / name).write_text(text, encoding="utf-8")
            written.append(folder / name)
        written += write_frames(board, folder)
    return [out / path.relative_to(folder) for path in written]


def generate(
    db: str | Path,
    out: str | Path,
    seed: int = 0,
    n_boot: int = stats.N_BOOT,
    force: bool = False,
) -> Leaderboard:
    """Read ``db``, compute the leaderboard and write it into ``out`` (see :func:`write`); an
    ``out`` that may not be written is refused before ``db`` is read."""
    check_output(out, force)
    ours, _ = inspect_output(Path(out))
    check_protected(out, ours, [db])  # before the database is read; again before replacing
    runs, results, training = load(db)
    board = build(
        runs,
        results,
        training,
        seed=seed,
        n_boot=n_boot,
        db_name=Path(db).name,
        preparations=load_preparations(db),
    )
    write(board, out, force, protect=[db])
    return board
