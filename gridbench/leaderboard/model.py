"""What the leaderboard says, as data: sections of entries, their ranking and paired comparisons.

The numbers come from :mod:`gridbench.stats`: an entry's statistics are the ``gridbench run``
summary of its results (:func:`~gridbench.stats.summarize_arrays`: same seed, same numbers);
the comparisons of a section share one resample of its scenarios
(:func:`~gridbench.stats.compare_pairs`).

Planning times are compared only where they were measured on the same node: a time comparison
of two entries pairs the scenarios both were timed on *on one node* (each result's node record,
:mod:`.load`), and :class:`Timing` says how many nodes and hardware classes (CPU model and
logical CPUs) timed a section and how many scenario pairs crossed nodes. ``--executor ray``
plans every planner's query for a scenario on one node, so a fresh sweep crosses none; results
of separate sweeps on different machines do, and the tables flag their time columns.

What an entry costs beside planning: its preparation (``Planner.prepare``, stored per run, map
and node: :func:`.load.load_preparations`) as ``prepare_s`` and ``index_bytes``, each the median
over the maps of each map's median over the nodes that prepared it, failed preparations left
out (:func:`preparation_costs`; None where the run has no successful preparation), and its
training record. :func:`mark_undominated` then marks the entries of a section that no other
entry beats on every one of :data:`DOMINANCE` (GPPC's *undominated* entries).

A run whose results are all ``untrained`` or all ``not-applicable`` (:data:`gridbench.stats.IDLE`)
is listed apart (:class:`Untrained`; :attr:`Section.untrained` and
:attr:`Section.not_applicable`), never ranked, compared, drawn or weighed for dominance.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any, cast

import numpy as np
import pandas as pd

from gridbench import stats
from gridbench.safe_yaml import loads_json
from gridbench.stats import Estimate

#: Per-query means (:data:`gridbench.stats.COUNTERS`) and their column titles; a counter gets a
#: column where some entry of the section has a non-zero (planner counters) or any (training) value.
COUNTERS = {
    "expansions": "expansions",
    "samples": "samples",
    "steps": "rollout steps",
    "train_steps": "training steps / query",
    "train_time_s": "training time / query s",
}
_PLANNER_COUNTERS = ("expansions", "samples", "steps")
_NAN = float("nan")


@dataclass
class Entry:
    """One run on one section: a planner with one configuration (and one set of weights)."""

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
    #: What training the run's weights cost (learned planners; None otherwise).
    train_steps: int | None = None
    train_time_s: float | None = None
    rank: int = 0
    #: Per-map preparation (:func:`preparation_costs`): the median over maps of each map's
    #: median over its nodes, in seconds and bytes; None where the run prepared no map.
    prepare_s: float | None = None
    index_bytes: float | None = None
    #: Maps with a successful preparation, and preparations (map, node) that failed.
    prepared_maps: int = 0
    prepare_failures: int = 0
    #: No other entry of the section is at least as good on every one of :data:`DOMINANCE` and
    #: better on one (:func:`mark_undominated`).
    undominated: bool = True
    #: What the run's weights were trained on (``runs.trained_on``: ``Declaration.trained_on``
    #: and ``matches``); empty where nothing is recorded (a database from before, weights that
    #: record nothing, a planner without weights).
    trained_on: dict[str, Any] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return self.finished and self.queries >= self.expected

    @property
    def prepares(self) -> bool:
        """The run prepared some map successfully (its preparation columns have values)."""
        return self.prepare_s is not None or self.index_bytes is not None

    @property
    def learned(self) -> bool:
        """A learner with weights of its own: its identity has a weights digest, or the run has
        a training record or says what it was trained on."""
        weights = bool(self.provenance.get("planner_identity", {}).get("weights"))
        trained = self.train_steps is not None or self.train_time_s is not None
        return weights or trained or bool(self.trained_on)

    @property
    def in_distribution(self) -> bool | None:
        """Whether the section's suite draws from the distribution the weights were trained on
        (``api.training_matches``, as the runner stored it); None where that is unknown."""
        matches = self.trained_on.get("matches")
        return matches if isinstance(matches, bool) else None

    def queries_text(self) -> str:
        if self.complete:
            return str(self.queries)
        total = max(self.expected, int(self.provenance.get("scenarios", 0)))
        if self.queries < total:
            return f"{self.queries} of {total} (incomplete)"
        return f"{self.queries} (run unfinished)"


@dataclass
class Untrained:
    """A run that did not plan on the section's suite: a learned planner with no weights for it
    (every result ``untrained``; listed apart from the ranking, with the command that trains
    it), or, with ``status`` ``not-applicable``, a planner that does not apply to it (listed
    apart under its own heading, with the reason)."""

    run_id: int
    planner: str
    config: str
    label: str
    queries: int
    #: The results' reason: the ``gridbench train ...`` command, or why it does not apply.
    command: str
    provenance: dict[str, Any]
    status: str = stats.UNTRAINED

    @property
    def reason(self) -> str:
        return self.command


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
    #: Time only: scenarios both timed, but on different nodes, left out of the comparison.
    cross_node: int = 0


@dataclass
class SearchRow:
    """One planner's search efficiency against the section's reference search, on the
    scenarios both planned (``paired``): the metrics of Neural A* (``stats.search_efficiency``)."""

    label: str
    planner: str
    paired: int
    opt: Estimate
    exp: Estimate
    hmean: Estimate
    ratio: Estimate


@dataclass
class SearchEfficiency:
    """The search-efficiency table of a section: every planner that counts expansions against
    the run that declared itself the reference search (``Declaration.search_reference``)."""

    reference: str
    rows: list[SearchRow]


@dataclass
class NodeRow:
    """A node that timed some of a section's queries, with one of its hardware classes."""

    node: str
    hardware: str  # CPU model and logical CPUs
    results: int  # the section's results with a planning time from it
    calibration_s: float  # median of those results' calibration figures (NaN: none recorded)


@dataclass
class Timing:
    """Where a section's planning times come from: its nodes and hardware classes, and how
    many (scenario, pair of entries) both timed were timed on one node (what the time
    comparisons use) or on different ones, and of those on different hardware classes."""

    nodes: list[NodeRow]
    classes: int
    pairs: int
    same_node: int
    cross_class: int

    @property
    def unpaired(self) -> bool:
        """Some scenario's entries were timed on different nodes: medians and p95 then compare
        the nodes as well as the planners (flagged beside the time columns)."""
        return self.same_node < self.pairs

    @property
    def node_count(self) -> int:
        """Nodes are (name, hardware class), one row each in ``nodes``."""
        return len(self.nodes)


@dataclass
class Section:
    """The leaderboard of one set of scenarios (a suite name and hash)."""

    suite: str
    suite_hash: str
    suite_path: str
    seed: int
    scenarios: int  # the suite's count
    distinct: int  # distinct scenario ids among the results (identical scenarios share one)
    #: Its heading and overview column label (:func:`section_titles`): the suite's name, and
    #: its movement model, seed, count or hash where these tell it apart.
    title: str
    slug: str
    entries: list[Entry]
    comparisons: list[Comparison]
    counters: list[str]
    times: dict[str, np.ndarray]
    curves: pd.DataFrame | None = None
    plots: dict[str, bytes] = field(default_factory=dict)
    untrained: list[Untrained] = field(default_factory=list)
    #: Runs of planners that do not apply to the suite (``not-applicable``), listed apart.
    not_applicable: list[Untrained] = field(default_factory=list)
    #: The suite's movement model (``gridbench.moves``), stored with its runs.
    moves: str = "4"
    #: Expansions and path lengths against a reference search, where one ran on the suite.
    search: SearchEfficiency | None = None
    #: Where its planning times come from (None without ranked entries).
    timing: Timing | None = None


@dataclass
class Leaderboard:
    db_name: str
    sections: list[Section]
    seed: int
    n_boot: int
    runs: pd.DataFrame
    results: pd.DataFrame
    #: The overview plot (SVG), once :func:`gridbench.leaderboard.write` has drawn it.
    overview_plot: bytes | None = None
    #: The "trained on -> evaluated on" rows (:func:`generalisation`), where some learner was
    #: evaluated off its training distribution; empty otherwise.
    generalisation: list[CrossRow] = field(default_factory=list)


@dataclass
class CrossCell:
    """One learner's entry on one section, in the "trained on -> evaluated on" table."""

    section: str  # the section's title
    label: str  # the entry's label there
    success: Estimate
    #: The section's suite draws from the training distribution (None: unknown).
    in_distribution: bool | None


@dataclass
class CrossRow:
    """One set of weights (a planner and its weights' digest, trained on one distribution)
    across the sections it was evaluated on."""

    planner: str
    #: The training suite's name (or distribution digest) as the run stored it.
    trained_on: str
    weights: str
    #: The row's name, unique in the table: the planner, and the weights' digest where the
    #: planner has several rows trained on the same suite.
    title: str
    #: By section title, in the board's section order.
    cells: dict[str, CrossCell]


def build(
    runs: pd.DataFrame,
    results: pd.DataFrame,
    training: pd.DataFrame | None = None,
    seed: int = 0,
    n_boot: int = stats.N_BOOT,
    db_name: str = "",
    preparations: pd.DataFrame | None = None,
) -> Leaderboard:
    """Every section's entries, ranking and comparisons from :func:`load`'s frames (no plots
    yet; see :func:`gridbench.leaderboard.write`); ``preparations``
    (:func:`.load.load_preparations`) gives the entries' preparation costs (none without it)."""
    counts = results.groupby("run_id").size()
    runs = runs[runs["run_id"].isin(counts.index)]
    if runs.empty:
        return Leaderboard(db_name, [], seed, n_boot, runs, results)
    hashes_per_suite = runs.groupby("suite")["suite_hash"].nunique()
    first_start = runs.groupby(["suite", "suite_hash"])["started"].min()
    order = sorted(first_start.index, key=lambda k: (k[0], first_start[k], k[1]))
    by_run = dict(tuple(results.groupby("run_id", sort=False)))
    prepared: dict[int, pd.DataFrame] = {}
    if preparations is not None and len(preparations):
        prepared = {
            int(cast(int, r)): rows for r, rows in preparations.groupby("run_id", sort=False)
        }
    sections = []
    slugs: set[str] = set()
    titles = section_titles(runs, order)
    for suite, suite_hash in order:
        section_runs = runs[(runs["suite"] == suite) & (runs["suite_hash"] == suite_hash)]
        section_runs = section_runs.sort_values(["planner", "planner_config", "run_id"])
        frames = {int(r): by_run[r] for r in section_runs["run_id"]}
        several = hashes_per_suite[suite] > 1
        title = titles[(suite, suite_hash)]
        sections.append(
            _section(section_runs, frames, training, several, seed, n_boot, slugs, prepared, title)
        )
    board = Leaderboard(db_name, sections, seed, n_boot, runs, results)
    board.generalisation = generalisation(sections)
    return board


def trained_on_name(record: dict[str, Any]) -> str:
    """The training distribution of a ``runs.trained_on`` record in a few words: its suite's
    name, else its distribution's digest; "" where the record names neither."""
    suite = record.get("suite")
    if isinstance(suite, str) and suite:
        return suite
    digest = record.get("distribution")
    if isinstance(digest, str) and digest:
        return f"distribution {digest}"
    return ""


def generalisation(sections: Sequence[Section]) -> list[CrossRow]:
    """The "trained on -> evaluated on" table: one row per set of weights (planner, weights
    digest and training distribution) that says what it was trained on, with its entries'
    success on every section it was evaluated on (the best ranked one where it has several
    there, say with other thread counts); only where some entry was evaluated off its
    training distribution (empty otherwise). Rows by planner, then training suite."""
    if not any(e.in_distribution is False for s in sections for e in s.entries):
        return []
    rows: dict[tuple[str, str, str, str], CrossRow] = {}
    for s in sections:
        for e in s.entries:  # in rank order: the first of a row on a section is its best
            name = trained_on_name(e.trained_on)
            if not name:
                continue
            weights = str(e.provenance.get("planner_identity", {}).get("weights") or "")
            digest = str(e.trained_on.get("distribution") or "")
            key = (e.planner, weights, name, digest)
            row = rows.setdefault(key, CrossRow(e.planner, name, weights, e.planner, {}))
            if s.title not in row.cells:
                row.cells[s.title] = CrossCell(s.title, e.label, e.success, e.in_distribution)
    ordered = sorted(rows.values(), key=lambda r: (r.planner, r.trained_on, r.weights))
    alike = Counter((r.planner, r.trained_on) for r in ordered)
    for r in ordered:
        if alike[(r.planner, r.trained_on)] > 1:
            r.title = f"{r.planner} weights {r.weights[:8] or 'unknown'}"
    return ordered


def overview_order(board: Leaderboard) -> list[str]:
    """The labels of a board's entries and untrained runs in overview order: by suites won
    (ranked first, ties included) descending, then by mean rank position (rank / entries
    ranked) over the suites where each is ranked, then by label; those never ranked (not
    trained or not applicable everywhere) last. Breadth counts: a planner first on five suites
    sits above one first on the only suite it ran."""
    position: dict[str, list[float]] = {}
    wins: dict[str, int] = {}
    for s in board.sections:
        for e in s.entries:
            position.setdefault(e.label, []).append(e.rank / len(s.entries))
            wins[e.label] = wins.get(e.label, 0) + (e.rank == 1)
        for u in [*s.untrained, *s.not_applicable]:
            position.setdefault(u.label, [])

    def key(label: str) -> tuple:
        ranks = position[label]
        mean = sum(ranks) / len(ranks) if ranks else 0.0
        return (not ranks, -wins.get(label, 0), mean, label)

    return sorted(position, key=key)


def section_titles(runs: pd.DataFrame, keys: Sequence[tuple[str, str]]) -> dict[tuple, str]:
    """A title per section ``(suite, suite_hash)`` of ``keys``, unique on the board: the suite's
    name, followed by what its runs stored that tells it apart (``·``-separated): its movement
    model (``moves octile``) where it is not ``4`` or the suite name's sections differ in it,
    its seed and its scenario count where that name's sections differ in them, and, where
    these still leave two titles alike, the hash's first 8 digits (the whole hash last)."""
    facts: dict[tuple, dict[str, str]] = {}
    for suite, suite_hash in keys:
        rows = runs[(runs["suite"] == suite) & (runs["suite_hash"] == suite_hash)]
        first = rows.sort_values("run_id").iloc[0]
        facts[(suite, suite_hash)] = {
            "moves": str(first["moves"]),
            "seed": str(int(first["seed"])),
            "scenarios": str(int(rows["scenarios"].max())),
        }
    titles: dict[tuple, str] = {}
    for name in dict.fromkeys(k[0] for k in keys):
        group = [k for k in keys if k[0] == name]

        def differ(field: str, group: list[tuple] = group) -> bool:
            return len({facts[k][field] for k in group}) > 1

        for k in group:
            f = facts[k]
            parts = [str(name)]
            if f["moves"] != "4" or differ("moves"):
                parts.append(f"moves {f['moves']}")
            if differ("seed"):
                parts.append(f"seed {f['seed']}")
            if differ("scenarios"):
                parts.append(f"{f['scenarios']} scenarios")
            titles[k] = " · ".join(parts)
    base = dict(titles)
    for digits in (8, None):  # what the stored runs show leaves two alike: name the hash
        counts = Counter(titles.values())
        for k in titles:
            if counts[titles[k]] > 1:
                titles[k] = f"{base[k]} · hash {k[1][:digits]}"
    seen: set[str] = set()
    for k in titles:  # a suite named like another's title: numbered, never alike
        title, n = titles[k], 2
        while title in seen:
            title, n = f"{titles[k]} ({n})", n + 1
        seen.add(title)
        titles[k] = title
    return titles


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
    runs, in suite order), one column per run, NaN where a run has no result (``""`` in
    ``node`` and ``hardware``: the node that timed it and that node's hardware class)."""

    ids: np.ndarray
    present: np.ndarray
    success: np.ndarray
    accuracy: np.ndarray
    time_s: np.ndarray
    node: np.ndarray
    hardware: np.ndarray

    @classmethod
    def of(cls, res: pd.DataFrame, run_ids: list[int]) -> _Matrices:
        scen = res.groupby("scenario_id")["scenario_index"].min().reset_index()
        in_order = scen.sort_values(["scenario_index", "scenario_id"], kind="mergesort")
        ids = in_order["scenario_id"].to_numpy()

        def table(column: str, values: pd.Series | None = None) -> pd.DataFrame:
            frame = res if values is None else res.assign(**{column: values})
            wide = frame.pivot(index="scenario_id", columns="run_id", values=column)
            return wide.reindex(index=ids, columns=run_ids)

        def wide(column: str) -> np.ndarray:
            return table(column).to_numpy(dtype=float)

        def labels(column: str, values: pd.Series) -> np.ndarray:
            return table(column, values).fillna("").to_numpy(dtype=str)

        hardware = hardware_class(res)
        return cls(
            ids=ids,
            present=~np.isnan(wide("scenario_index")),
            success=np.nan_to_num(wide("success")) > 0.5,
            accuracy=wide("accuracy"),
            time_s=wide("time_s"),
            # A node is its name and its hardware: one hostname with another CPU (a machine
            # replaced under the same name) is another node.
            node=labels("node", res["node"] + "\x1f" + hardware),
            hardware=labels("hardware", hardware),
        )

    @property
    def timed(self) -> np.ndarray:
        """Where a result has a planning time the time comparisons can use (finite, > 0)."""
        with np.errstate(invalid="ignore"):
            return self.present & np.isfinite(self.time_s) & (self.time_s > 0)


def hardware_class(res: pd.DataFrame) -> pd.Series:
    """Each result's hardware class: its node's CPU model and logical CPUs."""
    cpu = res["cpu"].where(res["cpu"] != "", "unknown CPU")
    return cpu + ", " + res["cores"].astype(str) + " CPUs"


def _timing(res: pd.DataFrame, mx: _Matrices, pairs: list[tuple[int, int]]) -> Timing:
    """Where ``res`` (a section's ranked results; ``mx`` its matrices) was timed, and how the
    columns ``pairs`` of ``mx`` pair on nodes."""
    timed = res[np.isfinite(res["time_s"].to_numpy(dtype=float))]
    timed = timed.assign(hardware=hardware_class(timed))
    nodes = [
        NodeRow(
            str(node),
            str(hardware),
            len(rows),
            float(rows["calibration_s"].median()) if rows["calibration_s"].notna().any() else _NAN,
        )
        for (node, hardware), rows in timed.groupby(["node", "hardware"], sort=True)
    ]
    ok = mx.timed
    both = same = cross_class = 0
    for i, j in pairs:
        b = ok[:, i] & ok[:, j]
        both += int(b.sum())
        same += int((b & (mx.node[:, i] == mx.node[:, j])).sum())
        cross_class += int((b & (mx.hardware[:, i] != mx.hardware[:, j])).sum())
    return Timing(nodes, len({n.hardware for n in nodes}), both, same, cross_class)


def _shown_counters(res: pd.DataFrame) -> list[str]:
    """Counters worth a column: planner counters that are not all zero, learner training
    figures that are present at all."""
    shown = []
    for c in COUNTERS:
        v = res[c].to_numpy(dtype=float)
        if np.nansum(np.abs(v)) > 0 if c in _PLANNER_COUNTERS else np.isfinite(v).any():
            shown.append(c)
    return shown


def _summary(planner: str, rows: pd.DataFrame, seed: int, n_boot: int) -> stats.Summary:
    """The run's summary: :func:`gridbench.stats.summarize` of its rows, in scenario order."""
    rows = rows.sort_values(["scenario_index", "scenario_id"], kind="mergesort")
    return stats.summarize_arrays(
        planner,
        rows["success"].to_numpy(dtype=bool),
        rows["accuracy"].to_numpy(dtype=float),
        rows["time_s"].to_numpy(dtype=float),
        rows["status"].to_numpy(dtype=str),
        {c: rows[c].to_numpy(dtype=float) for c in stats.COUNTERS},
        seed=seed,
        n_boot=n_boot,
    )


def _is_untrained(rows: pd.DataFrame) -> bool:
    return bool((rows["status"] == stats.UNTRAINED).all())


def _idle_status(rows: pd.DataFrame) -> str:
    """``untrained`` or ``not-applicable`` where every result of a run is one of
    :data:`gridbench.stats.IDLE` (``not-applicable`` only where all are), else ``""``."""
    status = rows["status"]
    if not status.isin(stats.IDLE).all():
        return ""
    return stats.NOT_APPLICABLE if (status == stats.NOT_APPLICABLE).all() else stats.UNTRAINED


def preparation_costs(rows: pd.DataFrame | None) -> tuple[float | None, float | None, int, int]:
    """``(prepare_s, index_bytes, maps, failures)`` of one run's preparations (rows of
    :func:`.load.load_preparations`): each figure the median over maps of each map's median
    over the nodes that prepared it, over successful preparations (``status`` empty) with the
    figure recorded (None where there is none); ``maps`` the maps with a successful
    preparation, ``failures`` the failed (map, node) preparations."""
    if rows is None or rows.empty:
        return None, None, 0, 0
    ok = rows[rows["status"] == ""]
    failures = len(rows) - len(ok)

    def median(column: str) -> float | None:
        values = ok[["map_id", column]].dropna()
        if values.empty:
            return None
        return float(values.groupby("map_id")[column].median().median())

    return median("prepare_s"), median("index_bytes"), int(ok["map_id"].nunique()), failures


def _section(
    section_runs: pd.DataFrame,
    frames: dict[int, pd.DataFrame],
    training: pd.DataFrame | None,
    several_hashes: bool,
    seed: int,
    n_boot: int,
    slugs: set[str],
    prepared: dict[int, pd.DataFrame] | None = None,
    title: str | None = None,
) -> Section:
    first = section_runs.iloc[0]
    suite, suite_hash = str(first["suite"]), str(first["suite_hash"])
    prepared = prepared or {}
    idle = {r: status for r, rows in frames.items() if (status := _idle_status(rows))}
    ranked_runs = section_runs[~section_runs["run_id"].isin(idle)]
    idle_runs = section_runs[section_runs["run_id"].isin(idle)]
    run_ids = [int(r) for r in ranked_runs["run_id"]]
    distinct = pd.concat(frames.values())["scenario_id"].nunique()
    labels = _labels(ranked_runs) | _labels(idle_runs)

    entries = []
    res = pd.concat([frames[r] for r in run_ids], ignore_index=True) if run_ids else None
    shown = _shown_counters(res) if res is not None else []
    for _, run in ranked_runs.iterrows():
        run_id, planner = int(run["run_id"]), str(run["planner"])
        summary = _summary(planner, frames[run_id], seed, n_boot)
        prepare_s, index_bytes, maps, prepare_failures = preparation_costs(prepared.get(run_id))
        entries.append(
            Entry(
                run_id=run_id,
                planner=planner,
                config=str(run["planner_config"]),
                label=labels[run_id],
                queries=summary.queries,
                expected=distinct,
                finished=not pd.isna(run["finished"]),
                success=summary.success,
                accuracy=summary.accuracy,
                time_median=summary.time_median,
                time_p95=summary.time_p95,
                counters={c: summary.counters[c] for c in shown},
                failures=summary.failures,
                provenance=provenance(run),
                train_steps=_optional(run["train_steps"], int),
                train_time_s=_optional(run["train_time_s"], float),
                prepare_s=prepare_s,
                index_bytes=index_bytes,
                prepared_maps=maps,
                prepare_failures=prepare_failures,
                trained_on=_json_dict(run.get("trained_on", "")),
            )
        )
    listed = [
        Untrained(
            run_id=int(run["run_id"]),
            planner=str(run["planner"]),
            config=str(run["planner_config"]),
            label=labels[int(run["run_id"])],
            queries=len(frames[int(run["run_id"])]),
            command=_command(frames[int(run["run_id"])]),
            provenance=provenance(run),
            status=idle[int(run["run_id"])],
        )
        for _, run in idle_runs.iterrows()
    ]
    ranked = rank(entries)
    mark_undominated(ranked)
    comparisons: list[Comparison] = []
    times: dict[str, np.ndarray] = {}
    timing = None
    if res is not None:
        mx = _Matrices.of(res, run_ids)
        column = {r: k for k, r in enumerate(run_ids)}
        comparisons = compare(ranked, column, mx, seed, n_boot)
        times = {
            e.label: mx.time_s[mx.present[:, column[e.run_id]], column[e.run_id]] for e in ranked
        }
        pairs = [(column[a.run_id], column[b.run_id]) for a, b in _pairs(ranked)]
        timing = _timing(res, mx, pairs)
    return Section(
        suite=suite,
        suite_hash=suite_hash,
        suite_path=str(first["suite_path"]),
        seed=int(first["seed"]),
        scenarios=int(section_runs["scenarios"].max()),
        distinct=distinct,
        title=title if title is not None else suite,
        slug=_slug(f"{suite}-{suite_hash[:8]}" if several_hashes else suite, slugs),
        entries=ranked,
        comparisons=comparisons,
        counters=shown,
        times=times,
        curves=_curves(ranked, training),
        untrained=[u for u in listed if u.status == stats.UNTRAINED],
        not_applicable=[u for u in listed if u.status == stats.NOT_APPLICABLE],
        moves=str(first["moves"]),
        search=None if res is None else _search_efficiency(ranked, ranked_runs, res, seed, n_boot),
        timing=timing,
    )


def _search_efficiency(
    entries: list[Entry], runs: pd.DataFrame, res: pd.DataFrame, seed: int, n_boot: int
) -> SearchEfficiency | None:
    """Every entry that counts expansions against the section's reference search (the first
    run whose identity has ``role: search-reference``), paired on the scenarios both planned."""
    from gridbench.api import SEARCH_REFERENCE

    roles = {
        int(r["run_id"]): _json_dict(r["planner_identity"]).get("role") for _, r in runs.iterrows()
    }
    reference = next((e for e in entries if roles.get(e.run_id) == SEARCH_REFERENCE), None)
    if reference is None:
        return None

    def frame(run_id: int) -> pd.DataFrame:
        rows = res[res["run_id"] == run_id]
        return rows.set_index("scenario_id")[["success", "path_length", "expansions"]]

    ref = frame(reference.run_id)
    rows = []
    for e in entries:
        if e.run_id == reference.run_id:
            continue
        mine = frame(e.run_id)
        if not (mine["expansions"].to_numpy(dtype=float) > 0).any():
            continue
        both = mine.join(ref, how="inner", lsuffix="", rsuffix="_ref")
        if both.empty:
            continue
        ok = both["success"].to_numpy(dtype=float) > 0.5
        ref_ok = both["success_ref"].to_numpy(dtype=float) > 0.5
        columns, defined = stats.search_columns(
            np.where(ok, both["path_length"].to_numpy(dtype=float), np.nan),
            both["expansions"].to_numpy(dtype=float),
            ok,
            np.where(ref_ok, both["path_length_ref"].to_numpy(dtype=float), np.nan),
            both["expansions_ref"].to_numpy(dtype=float),
            ref_ok,
        )
        est = stats.search_efficiency_estimates(columns, defined, seed=seed, n_boot=n_boot)
        rows.append(
            SearchRow(
                e.label,
                e.planner,
                int(defined.sum()),
                est["opt"],
                est["exp"],
                est["hmean"],
                est["ratio"],
            )
        )
    if not rows:
        return None
    return SearchEfficiency(reference.label, rows)


def _labels(section_runs: pd.DataFrame) -> dict[int, str]:
    """A label per run, unique in its section: the planner's name, followed by what tells its
    runs apart (configuration, then weights or version, then attempt) where it has several."""
    labels: dict[int, str] = {}
    for planner, runs in section_runs.groupby("planner", sort=False):
        several = {c: runs[c].nunique() > 1 for c in ("planner_config", "planner_identity")}
        several["attempt"] = runs["attempt"].nunique() > 1
        for _, run in runs.iterrows():
            parts = [str(planner)]
            if several["planner_config"]:
                parts.append(str(run["planner_config"]))
            if several["planner_identity"]:
                parts.append(_identity_text(_json_dict(run["planner_identity"])))
            if several["attempt"]:
                parts.append(f"attempt {int(run['attempt'])}")
            labels[int(run["run_id"])] = " ".join(parts)
    return labels


def _identity_text(identity: dict[str, Any]) -> str:
    if identity.get("weights"):
        return f"weights {str(identity['weights'])[:8]}"
    if identity.get("version"):
        return f"version {identity['version']}"
    return "no identity"


def _command(rows: pd.DataFrame) -> str:
    reasons = rows["reason"].fillna("").astype(str)
    reasons = reasons[reasons != ""]
    return str(reasons.value_counts().index[0]) if not reasons.empty else ""


def _optional(value: Any, kind: type) -> Any:
    if value is None or pd.isna(value):
        return None
    return kind(value)


def _curves(entries: list[Entry], training: pd.DataFrame | None) -> pd.DataFrame | None:
    """The section's learning curves (rows of the store's training curves of its entries)."""
    if training is None:
        return None
    curves = training[training["run_id"].isin([e.run_id for e in entries])]
    return None if curves.empty else curves


def _json_dict(text: Any) -> dict[str, Any]:
    try:
        value = loads_json(text)
    except (TypeError, ValueError):  # not JSON, or nested too deeply
        return {}
    return value if isinstance(value, dict) else {}


def provenance(run: pd.Series) -> dict[str, Any]:
    """What runs.jsonl and the provenance table say about a run."""
    return {
        "run_id": int(run["run_id"]),
        "suite": str(run["suite"]),
        "suite_path": str(run["suite_path"]),
        "suite_hash": str(run["suite_hash"]),
        "planner": str(run["planner"]),
        "planner_config": _json_dict(run["planner_config"]),
        "planner_identity": _json_dict(run["planner_identity"]),
        "attempt": int(run["attempt"]),
        "seed": int(run["seed"]),
        "scenarios": int(run["scenarios"]),
        "versions": _json_dict(run["versions"]),
        "git_commit": str(run["git_commit"]),
        "machine": _json_dict(run["machine"]),
        "train_steps": _optional(run["train_steps"], int),
        "train_time_s": _optional(run["train_time_s"], float),
        "weights_path": str(run["weights_path"]),
        "trained_on": _json_dict(run.get("trained_on", "")),
        "started": _iso(run["started"]),
        "finished": _iso(run["finished"]),
    }


def _iso(timestamp: float | None) -> str:
    if timestamp is None or (isinstance(timestamp, float) and math.isnan(timestamp)):
        return ""
    return datetime.fromtimestamp(float(timestamp), UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


# --------------------------------------------------------------------------------------------
# Ranking and comparisons

#: The ranking's criteria, in order: (attribute, higher is better).
CRITERIA = (("success", True), ("accuracy", True), ("time_median", False))


def rank(entries: Sequence[Entry]) -> list[Entry]:
    """Entries in rank order, with ``rank`` set (ties share a rank: 1, 1, 3, ...).

    Lexicographic, one criterion at a time (:data:`CRITERIA`): the entries are sorted by success
    rate; the best of them and every entry whose rate lies within the best's 95% interval
    (:func:`gridbench.stats.within`) form the first group, the best of the rest and the entries
    within its interval the next, and so on. Accuracy orders each group in the same way, then
    median planning time; entries still together after time share a rank. A tie is always
    judged against the best of its group, never passed on from one entry to the next, so the
    groups of a step are contiguous in its order and the ranking is one order without cycles: an
    entry ranked above another has the better estimate on the first criterion whose groups
    separate them.
    """

    def groups(members: list[Entry], level: int) -> list[list[Entry]]:
        if level == len(CRITERIA) or len(members) <= 1:
            return [sorted(members, key=lambda e: _rank_key(e, 0))]
        return [g for group in _split(members, level) for g in groups(group, level + 1)]

    ranked: list[Entry] = []
    for group in groups(list(entries), 0):
        for e in group:
            e.rank = len(ranked) + 1
        ranked += group
    return ranked


#: What dominance weighs (:func:`mark_undominated`): (name, how an entry gives it, higher is
#: better). A missing preparation or training figure counts as 0; an undefined success,
#: accuracy or planning time as the worst.
DOMINANCE: tuple[tuple[str, Callable[[Entry], float], bool], ...] = (
    ("success", lambda e: e.success.value, True),
    ("accuracy", lambda e: e.accuracy.value, True),
    ("time_median_s", lambda e: e.time_median.value, False),
    ("prepare_s", lambda e: e.prepare_s or 0.0, False),
    ("index_bytes", lambda e: e.index_bytes or 0.0, False),
    ("train_time_s", lambda e: e.train_time_s or 0.0, False),
)


def dominance_costs(e: Entry) -> tuple[float, ...]:
    """``e``'s figures of :data:`DOMINANCE` as costs (lower is better; undefined: ``inf``)."""
    out = []
    for _, value, higher in DOMINANCE:
        v = float(value(e))
        out.append(math.inf if math.isnan(v) else -v if higher else v)
    return tuple(out)


#: Figures within this relative difference of each other count as equal in dominance: the
#: accuracy of two planners' equally long octile paths may differ in the last bits of a float.
DOMINANCE_TOLERANCE = 1e-9


def _better(x: float, y: float) -> bool:
    """Cost ``x`` is lower than ``y`` by more than :data:`DOMINANCE_TOLERANCE` (relative)."""
    if math.isinf(x) or math.isinf(y):
        return x < y
    return x < y - DOMINANCE_TOLERANCE * max(abs(x), abs(y))


def dominates(a: Entry, b: Entry) -> bool:
    """``a`` is at least as good as ``b`` on every one of :data:`DOMINANCE` and better on one
    (figures within :data:`DOMINANCE_TOLERANCE` of each other are level)."""
    ca, cb = dominance_costs(a), dominance_costs(b)
    pairs = list(zip(ca, cb, strict=True))
    return not any(_better(y, x) for x, y in pairs) and any(_better(x, y) for x, y in pairs)


def mark_undominated(entries: Sequence[Entry]) -> None:
    """Set ``undominated`` on each of ``entries`` (one section's ranked entries): True where no
    other entry :func:`dominates` it. Point estimates, no intervals: GPPC's rule."""
    for e in entries:
        e.undominated = not any(dominates(o, e) for o in entries if o is not e)


def best_on_success(entries: Sequence[Entry]) -> list[Entry]:
    """The ranking's first group on success: the best entry and those within its interval."""
    return _split(list(entries), 0)[0] if entries else []


def _rank_key(e: Entry, level: int) -> tuple:
    """Point estimates from criterion ``level`` on, best first (undefined last), then names."""
    keys = []
    for attr, higher in CRITERIA[level:]:
        v = getattr(e, attr).value
        keys.append(math.inf if math.isnan(v) else (-v if higher else v))
    return (*keys, e.label, e.config)


def _split(members: list[Entry], level: int) -> list[list[Entry]]:
    """``members`` in order of criterion ``level``, cut into its groups: the best remaining
    entry and the entries within its interval, again and again."""
    attr = CRITERIA[level][0]
    ordered = sorted(members, key=lambda e: _rank_key(e, level))
    out = []
    while ordered:
        best = getattr(ordered[0], attr)
        # Sorted by this criterion, the entries within the best's interval come first (the
        # best always leads its group, even where its interval misses its own value).
        outside = (
            k for k, e in enumerate(ordered) if k and not stats.within(getattr(e, attr), best)
        )
        n = next(outside, len(ordered))
        out.append(ordered[:n])
        ordered = ordered[n:]
    return out


def _pairs(ranked: list[Entry]) -> list[tuple[Entry, Entry]]:
    """Every pair of entries, a above b in rank order."""
    return [(a, b) for i, a in enumerate(ranked) for b in ranked[i + 1 :]]


def compare(
    ranked: list[Entry], column: dict[int, int], mx: _Matrices, seed: int, n_boot: int
) -> list[Comparison]:
    """Every pair (a above b in rank order), on success, accuracy and planning time; time on
    the scenarios both were timed on on the same node (``mx.node``) only."""
    pairs = _pairs(ranked)
    if not pairs:
        return []
    columns = [(column[a.run_id], column[b.run_id]) for a, b in pairs]
    # Every pair of the section shares one resample of its scenarios: the bootstrap is paired.
    counts = stats.scenario_resample(len(mx.ids), n_boot, seed)
    tests = stats.compare_pairs(
        counts, columns, mx.present, mx.success, mx.accuracy, mx.time_s, timed_on=mx.node
    )
    timed = mx.timed
    cross = [
        int((timed[:, i] & timed[:, j] & (mx.node[:, i] != mx.node[:, j])).sum())
        for i, j in columns
    ]
    out = []
    for (a, b), t, crossed in zip(pairs, tests, cross, strict=True):
        significant = t.significant
        mcnemar = (
            f"McNemar exact p {_p_text(t.mcnemar.p_value)} "
            f"({t.mcnemar.only_a} vs {t.mcnemar.only_b} discordant)"
        )
        metrics = {  # metric: (effect, its sign says who is better, how, p-value)
            "success": (t.success, t.success.value, mcnemar, t.mcnemar.p_value),
            "accuracy": (t.accuracy, t.accuracy.value, _HOW["accuracy"], None),
            # Time as a ratio, B's time / A's (geometric mean over scenarios): > 1, A is faster.
            "time": (t.time_ratio, t.log_time_ratio.value, _HOW["time"], None),
        }
        for metric, (effect, sign, how, p_value) in metrics.items():
            verdict = _verdict(a.label, b.label, metric, sign, significant[metric])
            out.append(
                Comparison(
                    a.label,
                    b.label,
                    metric,
                    effect.n,
                    effect,
                    significant[metric],
                    verdict,
                    how,
                    p_value,
                    cross_node=crossed if metric == "time" else 0,
                )
            )
    return out


_HOW = {
    "accuracy": "paired bootstrap of the mean difference (both solved)",
    "time": "paired bootstrap of the geometric mean time ratio (timed on the same node)",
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
