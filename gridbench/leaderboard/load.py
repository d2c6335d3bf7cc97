"""The leaderboard's input: runs, results and learning curves (:func:`load`), and what preparing
maps cost (:func:`load_preparations`), read through :mod:`gridbench.store` (opened read-only)
into pandas frames.

Each result comes with the node that timed it (``node``, ``cpu``, ``cores``, ``calibration_s``:
:data:`gridbench.store.NODE_FIELDS`). A result stored without a node record (before the store
recorded nodes, or a query no worker answered for) is taken as timed on its run's machine (the
driver's, where a local run plans), with that machine's CPU count and an unknown CPU model.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from gridbench.errors import GridbenchError
from gridbench.safe_yaml import loads_json
from gridbench.store import (
    NODE_FIELDS,
    PREPARATION_FIELDS,
    RESULT_FIELDS,
    Store,
    require_database,
)

#: The runs columns the leaderboard reads, with the value a database from before a column
#: existed stands for (schema 1 has no identity, attempt or training record; databases from
#: before movement models have no ``moves``: their runs are all ``4``).
RUN_COLUMNS = {
    "run_id": None,
    "suite": None,
    "suite_path": None,
    "suite_hash": None,
    "planner": None,
    "planner_config": None,
    "seed": None,
    "scenarios": None,
    "versions": None,
    "git_commit": None,
    "machine": None,
    "started": None,
    "finished": None,
    "planner_identity": "{}",
    "attempt": 0,
    "train_steps": None,
    "train_time_s": None,
    "weights_path": "",
    "moves": "4",
    "trained_on": "",
}
#: The result columns the leaderboard reads: all but the path (and ``info``, read apart).
RESULT_COLUMNS = tuple(f for f in RESULT_FIELDS if f not in ("path", "info"))
#: Per-query training figures of learners that train on each query's own map, read from
#: a result's ``info``.
INFO_KEYS = ("train_steps", "train_time_s")


def load(db: str | Path) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame | None]:
    """``(runs, results, training)`` from a results database, opened read-only. ``training`` (the
    learners' logged curves, one row per run and step) is None when the database holds none."""
    path = Path(db)
    require_database(path)
    with Store(path, readonly=True) as store:
        store.check_values()  # a damaged value: one line naming table, column and row
        runs = store.runs()
        results = store.all_results([*RESULT_COLUMNS, *NODE_FIELDS, "info"])
        curves = store.training_curves()
    runs_frame = _runs(runs)
    return runs_frame, _with_nodes(_results(results), runs_frame), _curves(db, curves)


def load_preparations(db: str | Path) -> pd.DataFrame:
    """Every stored preparation (``Planner.prepare``), one row per (run, map, node) with
    :data:`gridbench.store.PREPARATION_FIELDS` (``prepare_s`` and ``index_bytes`` as floats, NaN
    where not recorded; ``status`` empty where it succeeded); no rows for a database from before
    the table or whose planners prepare nothing."""
    path = Path(db)
    require_database(path)
    with Store(path, readonly=True) as store:
        rows = store.preparations()
    return preparations_frame(rows)


def preparations_frame(rows: list[dict]) -> pd.DataFrame:
    """``Store.preparations`` rows as the frame :func:`load_preparations` returns."""
    frame = pd.DataFrame.from_records(rows, columns=list(PREPARATION_FIELDS))
    for column in ("prepare_s", "index_bytes", "peak_bytes"):
        frame[column] = pd.to_numeric(frame[column], errors="coerce").astype(float)
    frame["status"] = frame["status"].fillna("").astype(str)
    frame["reason"] = frame["reason"].fillna("").astype(str)
    frame["map_id"] = frame["map_id"].astype(str)
    frame["run_id"] = pd.to_numeric(frame["run_id"]).astype(int) if len(frame) else frame["run_id"]
    return frame


def _runs(rows: list[dict]) -> pd.DataFrame:
    records = [{"run_id": r["id"], **r} for r in rows]
    runs = pd.DataFrame.from_records(records, columns=list(RUN_COLUMNS))
    stored = set(rows[0]) if rows else set()
    for column, default in RUN_COLUMNS.items():
        if default is None:
            continue
        if column in stored:
            runs[column] = runs[column].fillna(default)
        else:  # a database from before the column existed
            runs[column] = pd.Series([default] * len(runs), index=runs.index)
    for column in ("train_steps", "train_time_s"):
        runs[column] = pd.to_numeric(runs[column], errors="coerce")
    return runs


def _results(rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame.from_records(rows, columns=["run_id", *RESULT_COLUMNS, *NODE_FIELDS, "info"])
    infos = [_json_dict(text) for text in df.pop("info")]
    for k in INFO_KEYS:
        df[k] = pd.to_numeric(pd.Series([i.get(k) for i in infos], dtype=object), errors="coerce")
    df["success"] = df["success"].astype(bool)
    return df


def _with_nodes(results: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """``results`` with every node record filled: where a result has none, its run's machine
    (``runs.machine``: name and CPUs; the CPU model unknown, an empty string)."""
    machines = {int(r): _json_dict(m) for r, m in zip(runs["run_id"], runs["machine"], strict=True)}
    missing = results["node"].isna()
    if missing.any():
        own = [machines.get(int(r), {}) for r in results.loc[missing, "run_id"]]
        results.loc[missing, "node"] = [str(m.get("node") or "unknown") for m in own]
        results.loc[missing, "cores"] = [_int(m.get("cpus")) for m in own]
    results["cpu"] = results["cpu"].fillna("").astype(str)
    results["cores"] = pd.to_numeric(results["cores"], errors="coerce").fillna(0).astype(int)
    results["node"] = results["node"].astype(str)
    results["calibration_s"] = pd.to_numeric(results["calibration_s"], errors="coerce")
    return results


def _int(value: object) -> int:
    return value if isinstance(value, int) and not isinstance(value, bool) else 0


def _json_dict(text: object) -> dict:
    if text == "{}" or not isinstance(text, str):
        return {}
    try:
        value = loads_json(text)
    except ValueError:  # not JSON, or nested too deeply (Store.check_values refuses that)
        return {}
    return value if isinstance(value, dict) else {}


def _curves(db: str | Path, rows: list[dict]) -> pd.DataFrame | None:
    if not rows:
        return None
    curves = pd.DataFrame.from_records(rows)
    if not {"run_id", "step"} <= set(curves.columns):
        raise GridbenchError(f"{db}: the training curves lack the columns run_id and step")
    return curves
