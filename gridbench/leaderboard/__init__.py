"""The leaderboard: per-suite tables with 95% intervals, paired comparisons, a ranking, plots, and
one self-contained HTML page, all read from the results database.

``gridbench leaderboard [--db PATH] [--out leaderboard/]`` writes into ``out``::

    README.md        the tables in Markdown, with the plots linked from plots/
    index.html       one static page (nothing fetched from a network): sortable tables, plots inline
    plots/*.svg      per suite: success and accuracy with intervals, ECDF of planning time, and
                     learners' training curves where the database holds them
    runs.jsonl       one line per run: its provenance (versions, commit, machine, suite hash, seed,
                     planner identity, training record)
    results/*.csv    per section, one row per (run, scenario): the results behind every number
                     (paths stay in the database; each file small enough to diff)
    failures.csv     per run, each failure status and reason with its count
    summary.csv      one row per (suite, run): every statistic with its interval
    comparisons.csv  one row per (suite, pair of planners, metric)

The package, by job: :mod:`.load` reads the database through :mod:`gridbench.store`;
:mod:`.model` makes sections, entries, the ranking and the comparisons; :mod:`.tables` (Markdown),
:mod:`.html`, :mod:`.plots` and :mod:`.csv` write them.

What a table row is:

- A *section* is one set of scenarios: a suite name with one suite hash (the hash covers the seed,
  the maps and the budget). A suite run again with ``--seed`` (or after its file changed) is
  another set of scenarios and gets its own section, titled with its seed and hash: results of
  different scenario sets are never pooled, so every comparison stays paired.
- An *entry* is one run: one planner with one configuration and one identity (version and
  weights) on one section. The same planner with two configurations, or with retrained weights,
  gives two entries, labelled with what tells them apart.
- A run that stopped early is shown with "n of N" queries and marked incomplete; its statistics
  are over the scenarios it has, its comparisons over the scenarios both sides have.
- A run whose results are all ``untrained`` (a learned planner with no weights for the suite's
  map distribution) did not fail: it is listed under its suite as not trained, with the
  ``gridbench train`` command its results give, and is neither ranked nor compared nor drawn;
  its summary.csv row has an empty rank.

Statistics (see :mod:`gridbench.stats`): an entry's numbers are exactly what ``gridbench run``
prints for the same results and seed (:func:`gridbench.stats.summarize`): success rate, accuracy
(over successful queries), mean expansions, samples and rollout steps, with percentile-bootstrap
95% intervals over scenarios; planning time median and p95 over all queries with their bootstrap
intervals. The bootstrap is seeded from ``--seed``, so the same database always gives the same
page. Comparisons are paired on ``scenario_id``: success by McNemar's exact test (effect:
difference of success rates), accuracy by a paired bootstrap of the mean difference on scenarios
both solved, planning time by a paired bootstrap of the geometric mean of per-scenario time ratios.

Ranking, per section: by success; entries whose success intervals overlap the best one's of their
group form a tie group, ordered in turn by accuracy, then by median planning time, the same way.
Entries still tied after planning time share a rank. Overlapping intervals are a conservative test;
the paired comparisons say more precisely which differences are significant.

Training (learners): a run's training steps and wall time (stored with the run) are shown beside
planning time ("training" column; ``train_steps``, ``train_time_s`` in summary.csv). Learners
that train on each query's own map (tabular Q-learning) report ``train_steps`` and
``train_time_s`` in each result's ``info``: their means per query get columns of their own
(``*_per_query`` in summary.csv). Learning curves the store holds (one row per run and logged
step) are drawn per section.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from gridbench import stats
from gridbench.errors import GridbenchError
from gridbench.leaderboard.csv import (
    comparisons_frame,
    failures_frame,
    results_frame,
    section_results,
    summary_frame,
    write_frames,
)
from gridbench.leaderboard.html import html_table, render_html
from gridbench.leaderboard.load import load
from gridbench.leaderboard.model import (
    COUNTERS,
    CRITERIA,
    Comparison,
    Entry,
    Leaderboard,
    Section,
    Untrained,
    build,
    provenance,
    rank,
)
from gridbench.leaderboard.plots import PLOT_NAMES, make_plots, plot_file
from gridbench.leaderboard.tables import (
    Cell,
    Table,
    comparison_table,
    markdown_table,
    md_escape,
    provenance_table,
    ranking_table,
    render_markdown,
    training_text,
    untrained_table,
)

__all__ = [
    "COUNTERS",
    "CRITERIA",
    "PLOT_NAMES",
    "Cell",
    "Comparison",
    "Entry",
    "Leaderboard",
    "Section",
    "Table",
    "Untrained",
    "build",
    "comparison_table",
    "comparisons_frame",
    "failures_frame",
    "generate",
    "html_table",
    "load",
    "make_plots",
    "markdown_table",
    "md_escape",
    "plot_file",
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


def write(board: Leaderboard, out: str | Path) -> list[Path]:
    """Write the leaderboard's files into ``out``; returns their paths."""
    out = Path(out)
    plots_dir = out / "plots"
    try:
        plots_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GridbenchError(f"{out}: cannot create the output folder: {exc}") from None
    written: list[Path] = []
    for s in board.sections:
        s.plots = make_plots(s)
        for name, svg in s.plots.items():
            path = out / plot_file(s, name)
            path.write_bytes(svg)
            written.append(path)
    # Plots of sections that are gone (ours only: <slug>-<plot>.svg).
    pattern = re.compile(rf".+-({'|'.join(PLOT_NAMES)})\.svg")
    for old in plots_dir.iterdir():
        if pattern.fullmatch(old.name) and old not in written:
            old.unlink()
    texts = {
        "README.md": render_markdown(board),
        "index.html": render_html(board),
        "runs.jsonl": "".join(
            json.dumps(provenance(run), sort_keys=True) + "\n" for _, run in board.runs.iterrows()
        ),
    }
    for name, text in texts.items():
        (out / name).write_text(text, encoding="utf-8")
        written.append(out / name)
    return written + write_frames(board, out)


def generate(
    db: str | Path, out: str | Path, seed: int = 0, n_boot: int = stats.N_BOOT
) -> Leaderboard:
    """Read ``db``, compute the leaderboard and write it into ``out``."""
    runs, results, training = load(db)
    board = build(runs, results, training, seed=seed, n_boot=n_boot, db_name=Path(db).name)
    write(board, out)
    return board
