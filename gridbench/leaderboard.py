"""The leaderboard: per-suite tables with 95% intervals, paired comparisons, a ranking, plots, and
one self-contained HTML page, all read from the results database.

``gridbench leaderboard [--db PATH] [--out leaderboard/]`` writes into ``out``::

    README.md        the tables in Markdown, with the plots linked from plots/
    index.html       one static page (nothing fetched from a network): sortable tables, plots inline
    plots/*.svg      per suite: success and accuracy with intervals, ECDF of planning time, and
                     learners' training curves where the database holds them
    runs.jsonl       one line per run: its provenance (versions, commit, machine, suite hash, seed)
    results/*.csv    per section, one row per (run, scenario): the results behind every number
                     (paths stay in the database; each file small enough to diff)
    failures.csv     per run, each failure reason with its count
    summary.csv      one row per (suite, planner): every statistic with its interval
    comparisons.csv  one row per (suite, pair of planners, metric)

What a table row is:

- A *section* is one set of scenarios: a suite name with one suite hash (the hash covers the seed,
  the maps and the budget). A suite run again with ``--seed`` (or after its file changed) is
  another set of scenarios and gets its own section, titled with its seed and hash: results of
  different scenario sets are never pooled, so every comparison stays paired.
- An *entry* is one run: one planner with one configuration on one section (the store keeps one
  run per suite hash, planner, configuration and seed). The same planner with two configurations
  gives two entries, labelled with their configuration.
- A run that stopped early is shown with "n of N" queries and marked incomplete; its statistics
  are over the scenarios it has, its comparisons over the scenarios both sides have.

Statistics (see :mod:`gridbench.stats`): success rate, accuracy (over successful queries), mean
expansions, samples and rollout steps, with percentile-bootstrap 95% intervals over scenarios;
planning time median and p95 over all queries with their bootstrap intervals. The bootstrap is
seeded from ``--seed`` and the suite hash, so the same database always gives the same page.
Comparisons are paired on ``scenario_id``: success by McNemar's exact test (effect: difference of
success rates), accuracy by a paired bootstrap of the mean difference on scenarios both solved,
planning time by a paired bootstrap of the geometric mean of per-scenario time ratios.

Ranking, per section: by success; entries whose success intervals overlap the best one's of their
group form a tie group, ordered in turn by accuracy, then by median planning time, the same way.
Entries still tied after planning time share a rank. Overlapping intervals are a conservative test;
the paired comparisons say more precisely which differences are significant.

Training (learners). The database holds no training records yet; the leaderboard reads two
optional sources and shows training columns and curves only where they are present:

- keys ``train_steps`` and ``train_time_s`` in a result's ``info`` (learners that train on each
  query's own map, e.g. tabular Q-learning): mean per query, with a 95% interval;
- a table ``training(run_id, step, wall_s, <metric>, ...)``, one row per logged point of a run's
  training (learners trained once per suite): the run's training steps (largest ``step``) and wall
  time (largest ``wall_s``), and a curve against ``step`` for every further numeric column.
"""

from __future__ import annotations

import base64
import hashlib
import html
import io
import itertools
import json
import math
import re
import sqlite3
import warnings
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gridbench import stats
from gridbench.errors import GridbenchError
from gridbench.metrics import Estimate
from gridbench.store import SCHEMA_VERSION

_NAN = float("nan")

#: Per-query means shown when some entry of a section has a non-zero (or present) value.
COUNTERS = {
    "expansions": "expansions",
    "samples": "samples",
    "steps": "rollout steps",
    "train_steps": "training steps / query",
    "train_time_s": "training time / query s",
}
#: Points per ECDF curve; longer curves are drawn through this many of their quantiles.
ECDF_POINTS = 500


@dataclass
class Entry:
    """One run on one section: a planner with one configuration."""

    run_id: int
    planner: str
    config: str
    label: str
    queries: int
    expected: int  # distinct scenarios of the section (identical scenarios share one id)
    finished: bool  # the run ended normally (it was not killed, or was resumed to the end)
    success: Estimate
    accuracy: Estimate
    time_median: Estimate
    time_p95: Estimate
    counters: dict[str, Estimate]
    failures: dict[str, int]
    provenance: dict[str, Any]
    training: dict[str, float] = field(default_factory=dict)
    rank: int = 0

    @property
    def complete(self) -> bool:
        return self.finished and self.queries >= self.expected

    def queries_text(self) -> str:
        if self.complete:
            return str(self.queries)
        total = max(self.expected, int(self.provenance.get("scenarios", 0)))
        if self.queries < total:
            return f"{self.queries} of {total} (incomplete)"
        return f"{self.queries} (run unfinished)"


@dataclass
class Comparison:
    """A paired comparison of entries ``a`` and ``b`` (``a`` ranked no lower) on one metric."""

    a: str
    b: str
    metric: str
    paired: int
    effect: Estimate
    significant: bool
    verdict: str
    test: str
    p_value: float | None = None


@dataclass
class Section:
    """The leaderboard of one set of scenarios (a suite name and hash)."""

    suite: str
    suite_hash: str
    suite_path: str
    seed: int
    scenarios: int  # the suite's count
    distinct: int  # distinct scenario ids among the results (identical scenarios share one)
    title: str
    slug: str
    entries: list[Entry]
    comparisons: list[Comparison]
    counters: list[str]
    times: dict[str, np.ndarray]
    curves: pd.DataFrame | None = None
    plots: dict[str, bytes] = field(default_factory=dict)


@dataclass
class Leaderboard:
    db_name: str
    sections: list[Section]
    seed: int
    n_boot: int
    runs: pd.DataFrame
    results: pd.DataFrame


# --------------------------------------------------------------------------------------------
# Reading the database


_RUN_COLUMNS = (
    "id AS run_id, suite, suite_path, suite_hash, planner, planner_config, seed, scenarios, "
    "versions, git_commit, machine, started, finished"
)
_RESULT_COLUMNS = (
    "run_id, scenario_id, scenario_index, success, status, reason, optimal, path_length, "
    "accuracy, time_s, expansions, samples, steps"
)
_INFO_KEYS = ("train_steps", "train_time_s")


def load(db: str | Path) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame | None]:
    """``(runs, results, training)`` from a results database, opened read-only. ``training`` is
    None when the database has no ``training`` table."""
    path = Path(db)
    if not path.is_file():
        raise GridbenchError(f"{db}: no such results database")
    try:
        conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    except sqlite3.Error as exc:
        raise GridbenchError(f"{db}: cannot open: {exc}") from None
    try:
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not {"runs", "results", "meta"} <= tables:
            raise GridbenchError(f"{db}: not a gridbench results database (no runs/results)")
        row = conn.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        version = row[0] if row else SCHEMA_VERSION
        if int(version) > SCHEMA_VERSION:
            raise GridbenchError(
                f"{db}: made by a newer gridbench (schema {version}, this one reads "
                f"{SCHEMA_VERSION})"
            )
        runs = pd.read_sql_query(f"SELECT {_RUN_COLUMNS} FROM runs ORDER BY id", conn)
        results = _read_results(conn)
        training = None
        if "training" in tables:
            training = pd.read_sql_query("SELECT * FROM training", conn)
            if not {"run_id", "step"} <= set(training.columns):
                raise GridbenchError(f"{db}: table training lacks the columns run_id and step")
    except sqlite3.DatabaseError as exc:
        raise GridbenchError(f"{db}: not a usable gridbench database: {exc}") from None
    finally:
        conn.close()
    return runs, results, training


def _read_results(conn: sqlite3.Connection) -> pd.DataFrame:
    extract = ", ".join(
        f"CASE WHEN json_valid(info) THEN json_extract(info, '$.{k}') END AS {k}"
        for k in _INFO_KEYS
    )
    try:
        df = pd.read_sql_query(f"SELECT {_RESULT_COLUMNS}, {extract} FROM results", conn)
    except pd.errors.DatabaseError:  # an SQLite built without JSON functions
        df = pd.read_sql_query(f"SELECT {_RESULT_COLUMNS}, info FROM results", conn)
        infos = [_json_dict(s) for s in df.pop("info")]
        for k in _INFO_KEYS:
            df[k] = [i.get(k) for i in infos]
    for k in _INFO_KEYS:
        df[k] = pd.to_numeric(df[k], errors="coerce")
    df["success"] = df["success"].astype(bool)
    return df


def _json_dict(text: Any) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except (TypeError, ValueError):
        return {}
    return value if isinstance(value, dict) else {}


# --------------------------------------------------------------------------------------------
# Statistics and ranking


def build(
    runs: pd.DataFrame,
    results: pd.DataFrame,
    training: pd.DataFrame | None = None,
    seed: int = 0,
    n_boot: int = stats.N_BOOT,
    db_name: str = "",
) -> Leaderboard:
    """Every section's entries, ranking and comparisons (no plots yet; see :func:`write`)."""
    counts = results.groupby("run_id").size()
    runs = runs[runs["run_id"].isin(counts.index)]
    if runs.empty:
        return Leaderboard(db_name, [], seed, n_boot, runs, results)
    hashes_per_suite = runs.groupby("suite")["suite_hash"].nunique()
    first_start = runs.groupby(["suite", "suite_hash"])["started"].min()
    order = sorted(first_start.index, key=lambda k: (k[0], first_start[k], k[1]))
    by_run = dict(tuple(results.groupby("run_id", sort=False)))
    sections = []
    slugs: set[str] = set()
    for suite, suite_hash in order:
        section_runs = runs[(runs["suite"] == suite) & (runs["suite_hash"] == suite_hash)]
        section_runs = section_runs.sort_values(["planner", "planner_config", "run_id"])
        frames = [by_run[r] for r in section_runs["run_id"]]
        several = hashes_per_suite[suite] > 1
        sections.append(
            _section(
                section_runs,
                pd.concat(frames, ignore_index=True),
                training,
                several_hashes=several,
                seed=seed,
                n_boot=n_boot,
                slugs=slugs,
            )
        )
    return Leaderboard(db_name, sections, seed, n_boot, runs, results)


def _seed_for(seed: int, *keys: str) -> np.random.SeedSequence:
    return np.random.SeedSequence([seed, *(zlib.crc32(k.encode()) for k in keys)])


def _slug(text: str, taken: set[str]) -> str:
    base = re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("._")[:60] or "suite"
    slug, i = base, 2
    while slug in taken:
        slug, i = f"{base}-{i}", i + 1
    taken.add(slug)
    return slug


@dataclass(frozen=True)
class _Matrices:
    """A section's results as (scenario x run) arrays: one row per scenario (the union over its
    runs, in suite order), one column per run, NaN where a run has no result."""

    ids: np.ndarray
    present: np.ndarray
    success: np.ndarray
    accuracy: np.ndarray
    time_s: np.ndarray
    counters: dict[str, np.ndarray]

    @classmethod
    def of(cls, res: pd.DataFrame, run_ids: list[int]) -> _Matrices:
        scen = res.groupby("scenario_id")["scenario_index"].min().reset_index()
        ids = scen.sort_values(["scenario_index", "scenario_id"], kind="mergesort")["scenario_id"]
        ids = ids.to_numpy()

        def wide(column: str) -> np.ndarray:
            table = res.pivot(index="scenario_id", columns="run_id", values=column)
            return table.reindex(index=ids, columns=run_ids).to_numpy(dtype=float)

        return cls(
            ids=ids,
            present=~np.isnan(wide("scenario_index")),
            success=np.nan_to_num(wide("success")) > 0.5,
            accuracy=wide("accuracy"),
            time_s=wide("time_s"),
            counters={c: wide(c) for c in COUNTERS},
        )

    def shown_counters(self) -> list[str]:
        """Counters worth a column: planner counters that are not all zero, learner training
        figures that are present at all."""
        return [
            c
            for c, v in self.counters.items()
            if (np.nansum(np.abs(v)) > 0 if c in _PLANNER_COUNTERS else np.isfinite(v).any())
        ]


_PLANNER_COUNTERS = ("expansions", "samples", "steps")


def _section(
    section_runs: pd.DataFrame,
    res: pd.DataFrame,
    training: pd.DataFrame | None,
    several_hashes: bool,
    seed: int,
    n_boot: int,
    slugs: set[str],
) -> Section:
    first = section_runs.iloc[0]
    suite, suite_hash = str(first["suite"]), str(first["suite_hash"])
    run_ids = [int(r) for r in section_runs["run_id"]]
    mx = _Matrices.of(res, run_ids)
    shown = mx.shown_counters()
    # Every mean of the section shares one resample of its scenarios: the bootstrap is paired.
    counts = stats.resample_counts(len(mx.ids), n_boot, _seed_for(seed, suite_hash))
    # Per-run means in one matrix product: success, accuracy, then each shown counter.
    values = [mx.success.astype(float), mx.accuracy] + [mx.counters[c] for c in shown]
    masks = [mx.present, mx.present & mx.success] + [mx.present] * len(shown)
    means = stats.mean_estimates(counts, np.hstack(values), np.hstack(masks))
    per_run = np.array(means, dtype=object).reshape(len(values), len(run_ids))

    configs_per_planner = section_runs.groupby("planner")["planner_config"].nunique()
    failed = res[~res["success"]].groupby("run_id")["status"]
    failures = {int(r): dict(sorted(g.value_counts().items())) for r, g in failed}
    entries = []
    for i, (_, run) in enumerate(section_runs.iterrows()):
        planner, config = str(run["planner"]), str(run["planner_config"])
        times = mx.time_s[mx.present[:, i] & np.isfinite(mx.time_s[:, i]), i]
        rng = np.random.default_rng(_seed_for(seed, suite_hash, planner, config))
        entries.append(
            Entry(
                run_id=run_ids[i],
                planner=planner,
                config=config,
                label=planner if configs_per_planner[planner] == 1 else f"{planner} {config}",
                queries=int(mx.present[:, i].sum()),
                expected=len(mx.ids),
                finished=not pd.isna(run["finished"]),
                success=per_run[0, i],
                accuracy=per_run[1, i],
                time_median=stats.quantile_ci(times, 0.5, n_boot, rng),
                time_p95=stats.quantile_ci(times, 0.95, n_boot, rng),
                counters={c: per_run[2 + k, i] for k, c in enumerate(shown)},
                failures={str(k): int(v) for k, v in failures.get(run_ids[i], {}).items()},
                provenance=_provenance(run),
            )
        )
    curves = _training(entries, training)
    ranked = rank(entries)
    column = {e.run_id: k for k, e in enumerate(entries)}
    return Section(
        suite=suite,
        suite_hash=suite_hash,
        suite_path=str(first["suite_path"]),
        seed=int(first["seed"]),
        scenarios=int(section_runs["scenarios"].max()),
        distinct=len(mx.ids),
        title=f"{suite} (seed {first['seed']}, hash {suite_hash})" if several_hashes else suite,
        slug=_slug(f"{suite}-{suite_hash[:8]}" if several_hashes else suite, slugs),
        entries=ranked,
        comparisons=_compare(ranked, column, mx, counts),
        counters=shown,
        times={
            e.label: mx.time_s[mx.present[:, column[e.run_id]], column[e.run_id]] for e in ranked
        },
        curves=curves,
    )


def _training(entries: list[Entry], training: pd.DataFrame | None) -> pd.DataFrame | None:
    """The section's rows of the ``training`` table (None if it has none); sets each entry's
    training steps (largest ``step``) and wall time (largest ``wall_s``)."""
    if training is None:
        return None
    curves = training[training["run_id"].isin([e.run_id for e in entries])]
    if curves.empty:
        return None
    for e in entries:
        rows = curves[curves["run_id"] == e.run_id]
        if not rows.empty:
            e.training["steps"] = float(rows["step"].max())
            if "wall_s" in rows:
                e.training["wall_s"] = float(rows["wall_s"].max())
    return curves


def _provenance(run: pd.Series) -> dict[str, Any]:
    return {
        "run_id": int(run["run_id"]),
        "suite": str(run["suite"]),
        "suite_path": str(run["suite_path"]),
        "suite_hash": str(run["suite_hash"]),
        "planner": str(run["planner"]),
        "planner_config": _json_dict(run["planner_config"]),
        "seed": int(run["seed"]),
        "scenarios": int(run["scenarios"]),
        "versions": _json_dict(run["versions"]),
        "git_commit": str(run["git_commit"]),
        "machine": _json_dict(run["machine"]),
        "started": _iso(run["started"]),
        "finished": _iso(run["finished"]),
    }


def _iso(timestamp: Any) -> str:
    if timestamp is None or (isinstance(timestamp, float) and math.isnan(timestamp)):
        return ""
    return datetime.fromtimestamp(float(timestamp), UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


#: The ranking's criteria, in order: (attribute, higher is better).
CRITERIA = (("success", True), ("accuracy", True), ("time_median", False))


def rank(entries: Sequence[Entry]) -> list[Entry]:
    """Entries in rank order, with ``rank`` set (ties share a rank: 1, 1, 3, ...).

    By success; the entries whose interval overlaps the best remaining one's form a tie group,
    ordered in turn by accuracy, then median planning time, the same way.
    """

    def key(e: Entry, level: int) -> tuple:
        keys = []
        for attr, higher in CRITERIA[level:]:
            v = getattr(e, attr).value
            keys.append(math.inf if math.isnan(v) else (-v if higher else v))
        return (*keys, e.label, e.config)

    def groups(members: list[Entry], level: int) -> list[list[Entry]]:
        if level == len(CRITERIA) or len(members) <= 1:
            return [sorted(members, key=lambda e: key(e, 0))]
        attr = CRITERIA[level][0]
        ordered = sorted(members, key=lambda e: key(e, level))
        out: list[list[Entry]] = []
        current = [ordered[0]]
        for e in ordered[1:]:
            if stats.overlap(getattr(current[0], attr), getattr(e, attr)):
                current.append(e)
            else:
                out += groups(current, level + 1)
                current = [e]
        return out + groups(current, level + 1)

    ranked: list[Entry] = []
    for group in groups(list(entries), 0):
        for e in group:
            e.rank = len(ranked) + 1
        ranked += group
    return ranked


def _compare(
    ranked: list[Entry], column: dict[int, int], mx: _Matrices, counts: np.ndarray
) -> list[Comparison]:
    """Every pair (a above b in rank order), on success, accuracy and planning time."""
    pairs = [(a, b) for i, a in enumerate(ranked) for b in ranked[i + 1 :]]
    if not pairs:
        return []
    present, success = mx.present, mx.success
    with np.errstate(divide="ignore", invalid="ignore"):
        log_t = np.where(mx.time_s > 0, np.log(mx.time_s), np.nan)
    diffs, masks = [], []
    for a, b in pairs:
        i, j = column[a.run_id], column[b.run_id]
        both = present[:, i] & present[:, j]
        diffs += [
            success[:, i].astype(float) - success[:, j],
            mx.accuracy[:, i] - mx.accuracy[:, j],
            log_t[:, j] - log_t[:, i],
        ]
        masks += [both, both & success[:, i] & success[:, j], both]
    est = stats.mean_estimates(counts, np.column_stack(diffs), np.column_stack(masks))
    out = []
    for k, (a, b) in enumerate(pairs):
        i, j = column[a.run_id], column[b.run_id]
        both = present[:, i] & present[:, j]
        test = stats.mcnemar(success[both, i], success[both, j])
        succ, acc, log_ratio = est[3 * k : 3 * k + 3]
        # Time as a ratio, B's time / A's (the geometric mean over scenarios): above 1, A is faster.
        ratio = Estimate(
            *(math.exp(x) for x in (log_ratio.value, log_ratio.low, log_ratio.high)), log_ratio.n
        )
        mcnemar = (
            f"McNemar exact p {_p_text(test.p_value)} ({test.only_a} vs {test.only_b} discordant)"
        )
        tests = {  # metric: (effect, its sign says who is better, significant, how, p-value)
            "success": (succ, succ.value, test.p_value < stats.ALPHA, mcnemar, test.p_value),
            "accuracy": (acc, acc.value, stats.excludes(acc), _HOW["accuracy"], None),
            "time": (ratio, log_ratio.value, stats.excludes(log_ratio), _HOW["time"], None),
        }
        for metric, (effect, sign, significant, how, p_value) in tests.items():
            verdict = _verdict(a.label, b.label, metric, sign, significant)
            out.append(
                Comparison(
                    a.label, b.label, metric, effect.n, effect, significant, verdict, how, p_value
                )
            )
    return out


_HOW = {
    "accuracy": "paired bootstrap of the mean difference (both solved)",
    "time": "paired bootstrap of the geometric mean time ratio",
}


def _p_text(p: float) -> str:
    return "< 1e-12" if p < 1e-12 else f"= {p:.3g}"


def _verdict(a: str, b: str, metric: str, effect: float, significant: bool) -> str:
    """``"A beats B on success: significant"``; ``effect`` > 0 means A is better."""
    if math.isnan(effect):
        what = "no scenario both solved" if metric == "accuracy" else "no paired results"
        return f"{a} vs {b} on {metric}: {what}"
    if effect == 0:
        return f"{a} and {b} are level on {metric}: not significant"
    better, worse = (a, b) if effect > 0 else (b, a)
    return (
        f"{better} beats {worse} on {metric}: {'significant' if significant else 'not significant'}"
    )


# --------------------------------------------------------------------------------------------
# Tables: one model, rendered as Markdown and as HTML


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


def ranking_table(section: Section) -> Table:
    """The ranking of one section: one row per entry."""
    has_training = [k for k in ("steps", "wall_s") if any(k in e.training for e in section.entries)]
    headers = ["rank", "planner", "config", "queries", "success [95% CI]", "accuracy [95% CI]"]
    headers += ["time median ms [95% CI]", "time p95 ms [95% CI]"]
    headers += [f"{COUNTERS[c]} [95% CI]" for c in section.counters]
    headers += [
        {"steps": "training steps", "wall_s": "training wall time s"}[k] for k in has_training
    ]
    headers += ["failures"]
    numeric = [True, False, False, True, True, True, True, True]
    numeric += [True] * (len(section.counters) + len(has_training)) + [False]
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
        row += [_interval(e.counters[c], _count_fmt(e.counters[c])) for c in section.counters]
        row += [
            Cell(
                _num(e.training.get(k, _NAN), "{:,.0f}" if k == "steps" else "{:.4g}"),
                e.training.get(k),
            )
            for k in has_training
        ]
        failures = ", ".join(f"{k}: {v}" for k, v in e.failures.items()) or "-"
        rows.append([*row, Cell(failures)])
    return Table(headers, numeric, rows, "ranking")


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
    headers = ["planner", "run", "seed", "commit", "versions", "machine", "started", "finished"]
    rows = []
    for e in section.entries:
        p = e.provenance
        versions = ", ".join(f"{k} {v}" for k, v in sorted(p["versions"].items()))
        m = p["machine"]
        machine = ", ".join(
            str(v) for v in (m.get("node"), m.get("system"), m.get("machine")) if v
        ) + (f", {m['cpus']} CPUs" if m.get("cpus") else "")
        rows.append(
            [
                Cell(e.label),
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


def html_table(table: Table, table_id: str) -> str:
    h = html.escape
    head = "".join(
        f'<th scope="col" data-type="{"num" if n else "text"}" tabindex="0">{h(t)}</th>'
        for t, n in zip(table.headers, table.numeric, strict=True)
    )
    body = []
    for row in table.rows:
        cells = []
        for c, n in zip(row, table.numeric, strict=True):
            value = "" if not n or c.value is None else f' data-value="{h(repr(float(c.value)))}"'
            cells.append(f"<td{value}>{h(c.text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return (
        f'<div class="scroll"><table class="sortable {h(table.name)}" id="{h(table_id)}">'
        f"<thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table></div>"
    )


# --------------------------------------------------------------------------------------------
# Plots (matplotlib without pyplot: no global state, no display)

_PLOT_NAMES = ("intervals", "time-ecdf", "training")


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


# --------------------------------------------------------------------------------------------
# The files

_INTRO = """\
Every interval is a 95% percentile-bootstrap interval over the suite's scenarios ({n_boot} \
resamples, seed {seed}). Accuracy is BFS optimum / path length over successful queries; planning \
time is over all queries. Ranking: by success, then accuracy, then median planning time; entries \
whose intervals overlap on all three share a rank. Comparisons are paired on the same scenarios: \
success by McNemar's exact test, accuracy and time by a paired bootstrap; "significant" means at \
the 5% level for that one comparison (no correction for the number of comparisons, so about one in \
twenty true ties may read as significant). Effects: success and accuracy as A − B, time as B's \
time ÷ A's time (above 1: A is faster)."""


def _scenarios_text(s: Section) -> str:
    if s.distinct < s.scenarios:
        return f"{s.scenarios} scenarios ({s.distinct} distinct: identical ones share an id)"
    return f"{s.scenarios} scenarios"


def _plot_file(section: Section, name: str) -> str:
    return f"plots/{section.slug}-{name}.svg"


def render_markdown(board: Leaderboard) -> str:
    lines = [
        "# gridbench leaderboard",
        "",
        f"Written by `gridbench leaderboard` from {md_escape(board.db_name)}. "
        "`make leaderboard` regenerates the reference one.",
        "",
        _INTRO.format(n_boot=board.n_boot, seed=board.seed),
        "",
    ]
    if not board.sections:
        lines.append("The database holds no results yet.")
    for s in board.sections:
        lines += [
            f"## {md_escape(s.title)}",
            "",
            f"suite file {md_escape(s.suite_path)} · hash {md_escape(s.suite_hash)} · "
            f"seed {s.seed} · {_scenarios_text(s)} · {len(s.entries)} planners",
            "",
            "### Ranking",
            "",
            markdown_table(ranking_table(s)),
            "",
        ]
        if s.comparisons:
            shown, note = _markdown_comparisons(s)
            lines += ["### Paired comparisons", ""] + ([note, ""] if note else [])
            lines += [markdown_table(comparison_table(shown)), ""]
        lines += ["### Plots", ""]
        for name in s.plots:
            lines.append(f"![{name}]({_plot_file(s, name)})")
        lines += ["", "### Provenance", "", markdown_table(provenance_table(s)), ""]
    return "\n".join(lines)


_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5rem;color:#222;max-width:110rem}
table{border-collapse:collapse;margin:.5rem 0 1.5rem;font-size:.85rem}
th,td{border:1px solid #ccc;padding:.25rem .5rem;text-align:left;vertical-align:top}
th{background:#f3f3f3;cursor:pointer;user-select:none;white-space:nowrap}
th[aria-sort=ascending]::after{content:" \\25B2"}th[aria-sort=descending]::after{content:" \\25BC"}
td[data-value]{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
div.scroll{overflow-x:auto}
img{max-width:100%;display:block;margin:.5rem 0}p.note{max-width:60rem}
"""

# Sorting: a click on a header sorts by that column (numbers by data-value), a second click
# reverses; rows are moved, never rebuilt from text, so no cell is ever parsed as HTML.
_JS = """
(function () {
  "use strict";
  function key(cell, numeric) {
    if (!numeric) { return cell.textContent.toLowerCase(); }
    var v = cell.getAttribute("data-value");
    var x = v === null ? NaN : parseFloat(v);
    return isNaN(x) ? null : x;
  }
  function sortBy(table, th, index) {
    var numeric = th.getAttribute("data-type") === "num";
    var ascending = th.getAttribute("aria-sort") !== "ascending";
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = key(a.cells[index], numeric), y = key(b.cells[index], numeric);
      if (x === y) { return 0; }
      if (x === null) { return 1; }
      if (y === null) { return -1; }
      return (x < y ? -1 : 1) * (ascending ? 1 : -1);
    });
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (h) {
      h.removeAttribute("aria-sort");
    });
    th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
    rows.forEach(function (r) { body.appendChild(r); });
  }
  Array.prototype.forEach.call(document.querySelectorAll("table.sortable"), function (table) {
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, index) {
      th.addEventListener("click", function () { sortBy(table, th, index); });
      th.addEventListener("keydown", function (ev) {
        if (ev.key === "Enter" || ev.key === " ") { ev.preventDefault(); sortBy(table, th, index); }
      });
    });
  });
})();
"""


def render_html(board: Leaderboard) -> str:
    h = html.escape
    script_hash = base64.b64encode(hashlib.sha256(_JS.encode()).digest()).decode()
    csp = (
        "default-src 'none'; img-src data:; style-src 'unsafe-inline'; "
        f"script-src 'sha256-{script_hash}'"
    )
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{h(csp)}">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        "<title>gridbench leaderboard</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>gridbench leaderboard</h1>",
        f'<p class="note">Written by <code>gridbench leaderboard</code> from '
        f"<code>{h(board.db_name)}</code>. Click a column header to sort by it.</p>",
        f'<p class="note">{h(_INTRO.format(n_boot=board.n_boot, seed=board.seed))}</p>',
    ]
    if not board.sections:
        parts.append("<p>The database holds no results yet.</p>")
    else:
        links = "".join(
            f'<li><a href="#s{k}">{h(s.title)}</a></li>' for k, s in enumerate(board.sections)
        )
        parts.append(f"<nav><ul>{links}</ul></nav>")
    for k, s in enumerate(board.sections):
        parts += [
            f'<section id="s{k}" data-suite="{h(s.suite)}">',
            f"<h2>{h(s.title)}</h2>",
            f"<p><code>{h(s.suite_path)}</code> · hash {h(s.suite_hash)} · seed {s.seed} · "
            f"{h(_scenarios_text(s))} · {len(s.entries)} planners</p>",
            "<h3>Ranking</h3>",
            html_table(ranking_table(s), f"ranking-{k}"),
        ]
        if s.comparisons:
            pairs = len(s.comparisons) // 3
            parts += [
                "<h3>Paired comparisons</h3>",
                # Open unless long: 10 planners make 45 pairs.
                f"<details{' open' if pairs <= 10 else ''}><summary>{pairs} pairs × success, "
                "accuracy, time</summary>",
                html_table(comparison_table(s.comparisons), f"pairs-{k}"),
                "</details>",
            ]
        parts.append("<h3>Plots</h3>")
        for name, svg in s.plots.items():
            data = base64.b64encode(svg).decode()
            alt = f"{s.title}: {name}"
            parts.append(f'<img alt="{h(alt)}" src="data:image/svg+xml;base64,{data}">')
        parts += [
            "<details><summary>Provenance</summary>",
            html_table(provenance_table(s), f"provenance-{k}"),
            "</details></section>",
        ]
    parts += [f"<script>{_JS}</script>", "</body></html>", ""]
    return "\n".join(parts)


def _estimate_columns(prefix: str, est: Estimate, scale: float = 1.0) -> dict[str, float]:
    return {
        prefix: est.value * scale,
        f"{prefix}_low": est.low * scale,
        f"{prefix}_high": est.high * scale,
    }


def summary_frame(board: Leaderboard) -> pd.DataFrame:
    rows = []
    for s in board.sections:
        for e in s.entries:
            row: dict[str, Any] = {
                "suite": s.suite,
                "suite_hash": s.suite_hash,
                "rank": e.rank,
                "planner": e.planner,
                "planner_config": e.config,
                "run_id": e.run_id,
                "queries": e.queries,
                "scenarios": e.expected,
                "finished": e.finished,
            }
            row |= _estimate_columns("success", e.success)
            row |= _estimate_columns("accuracy", e.accuracy)
            row |= _estimate_columns("time_median_s", e.time_median)
            row |= _estimate_columns("time_p95_s", e.time_p95)
            for c, est in e.counters.items():
                row |= _estimate_columns(c, est)
            for k, v in e.training.items():
                row[f"training_{k}"] = v
            row["failures"] = json.dumps(e.failures, sort_keys=True)
            rows.append(row)
    return pd.DataFrame(rows)


def comparisons_frame(board: Leaderboard) -> pd.DataFrame:
    rows = [
        {
            "suite": s.suite,
            "suite_hash": s.suite_hash,
            "a": c.a,
            "b": c.b,
            "metric": c.metric,
            "paired": c.paired,
            "effect": c.effect.value,
            "effect_low": c.effect.low,
            "effect_high": c.effect.high,
            "significant": c.significant,
            "p_value": c.p_value,
            "verdict": c.verdict,
            "test": c.test,
        }
        for s in board.sections
        for c in s.comparisons
    ]
    return pd.DataFrame(rows)


def results_frame(board: Leaderboard) -> pd.DataFrame:
    """The results behind the leaderboard, one row per (run, scenario), in a stable order."""
    keys = board.runs[["run_id", "suite", "suite_hash", "planner", "planner_config", "seed"]]
    df = keys.merge(board.results, on="run_id", how="inner")
    df["success"] = df["success"].astype(int)
    df = df.sort_values(["suite", "suite_hash", "planner", "planner_config", "scenario_index"])
    df = df.drop(columns=["run_id"])
    return df.drop(columns=[k for k in _INFO_KEYS if df[k].isna().all()])


def failures_frame(results: pd.DataFrame) -> pd.DataFrame:
    """Failure reasons counted per run: a reason repeated on thousands of rows, said once."""
    failed = results[results["success"] == 0]
    keys = ["suite", "suite_hash", "planner", "planner_config", "status", "reason"]
    counts = failed.groupby(keys, sort=True).size().reset_index(name="count")
    return counts.sort_values(keys, kind="stable")


def section_results(results: pd.DataFrame, section: Section) -> pd.DataFrame:
    """One section's rows of ``results`` without the columns that name the section or the
    reason (it is in failures.csv)."""
    rows = results[
        (results["suite"] == section.suite) & (results["suite_hash"] == section.suite_hash)
    ]
    return rows.drop(columns=["suite", "suite_hash", "seed", "reason"])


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
            path = out / _plot_file(s, name)
            path.write_bytes(svg)
            written.append(path)
    # Plots of sections that are gone (ours only: <slug>-<plot>.svg).
    pattern = re.compile(rf".+-({'|'.join(_PLOT_NAMES)})\.svg")
    for old in plots_dir.iterdir():
        if pattern.fullmatch(old.name) and old not in written:
            old.unlink()
    texts = {
        "README.md": render_markdown(board),
        "index.html": render_html(board),
        "runs.jsonl": "".join(
            json.dumps(_provenance(run), sort_keys=True) + "\n" for _, run in board.runs.iterrows()
        ),
    }
    for name, text in texts.items():
        (out / name).write_text(text, encoding="utf-8")
        written.append(out / name)
    results = results_frame(board)
    results_dir = out / "results"
    results_dir.mkdir(exist_ok=True)
    frames = {f"results/{s.slug}.csv": section_results(results, s) for s in board.sections}
    for old in results_dir.glob("*.csv"):
        if f"results/{old.name}" not in frames:
            old.unlink()
    frames.update(
        {
            "failures.csv": failures_frame(results),
            "summary.csv": summary_frame(board),
            "comparisons.csv": comparisons_frame(board),
        }
    )
    for name, frame in frames.items():
        frame.to_csv(out / name, index=False, float_format="%.6g", lineterminator="\n")
        written.append(out / name)
    return written


def generate(
    db: str | Path, out: str | Path, seed: int = 0, n_boot: int = stats.N_BOOT
) -> Leaderboard:
    """Read ``db``, compute the leaderboard and write it into ``out``."""
    runs, results, training = load(db)
    board = build(runs, results, training, seed=seed, n_boot=n_boot, db_name=Path(db).name)
    write(board, out)
    return board
