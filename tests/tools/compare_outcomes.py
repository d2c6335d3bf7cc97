"""Compare the outcomes of two results databases, per (suite, planner, config, scenario).

    python tests/tools/compare_outcomes.py BEFORE.sqlite AFTER.sqlite [--noise OTHER.sqlite]

Prints, per planner, how many (planner, scenario) results agree on success and path length,
and lists those that do not: the ones whose new status is a rule change (``too-long``,
``untrained``) apart from the rest. ``--noise`` names a second database made by the same
code as BEFORE: a planner with any result that differs between BEFORE and it is
timing-dependent (sampling planners under a time limit), and its differences are counted
apart. Reads the databases with sqlite3 directly,
so that it works on any schema version. Exit code 1 if an unexplained difference remains.
"""

from __future__ import annotations

import argparse
import sqlite3
import sys
from collections import Counter, defaultdict

RULE_CHANGES = ("too-long", "untrained")


def outcomes(path: str) -> dict[tuple, tuple]:
    """(suite hash, planner, config, scenario id) -> (success, path length, status), taking the
    latest run of each (suite hash, planner, config)."""
    conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    rows = conn.execute(
        "SELECT r.suite_hash, r.planner, r.planner_config, x.scenario_id, x.success, "
        "x.path_length, x.status, r.id FROM results x JOIN runs r ON r.id = x.run_id "
        "ORDER BY r.id"
    )
    out = {}
    for suite, planner, config, scenario, success, length, status, _ in rows:
        out[(suite, planner, config, scenario)] = (bool(success), length, status)
    conn.close()
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after")
    parser.add_argument(
        "--noise",
        action="append",
        default=[],
        help="another database made as BEFORE was (repeatable)",
    )
    args = parser.parse_args(argv)
    before, after = outcomes(args.before), outcomes(args.after)
    noisy = set()
    for other in args.noise:
        again = outcomes(other)
        noisy |= {k[1] for k in before if k in again and before[k][:2] != again[k][:2]}
    per_planner: dict[str, Counter] = defaultdict(Counter)
    listed: list[str] = []
    unexplained = 0
    for key in sorted(set(before) | set(after)):
        planner = key[1]
        if key not in after or key not in before:
            per_planner[planner]["missing"] += 1
            unexplained += 1
            listed.append(f"  MISSING in {'after' if key not in after else 'before'}: {key}")
            continue
        b, a = before[key], after[key]
        if a[2] in RULE_CHANGES and b[2] != a[2]:
            per_planner[planner][f"rule:{a[2]}"] += 1
            listed.append(f"  rule change {b[2]} -> {a[2]}: {key[1]} on {key[0]} {key[3]}")
        elif b[:2] == a[:2]:
            per_planner[planner]["same"] += 1
        elif planner in noisy:
            per_planner[planner]["timing-dependent"] += 1
        else:
            per_planner[planner]["different"] += 1
            unexplained += 1
            listed.append(f"  DIFFERENT {b} -> {a}: {key}")
    for planner in sorted(per_planner):
        counts = per_planner[planner]
        total = sum(counts.values())
        detail = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        print(f"{planner:22s} {total:5d} results: {detail}")
    if listed:
        print("differences:")
        listed.sort(key=lambda line: "rule change" in line)  # unexplained ones first
        print("\n".join(listed[:200]))
        if len(listed) > 200:
            print(f"  ... and {len(listed) - 200} more")
    if noisy:
        names = ", ".join(sorted(noisy))
        print(f"timing-dependent planners (BEFORE differs from --noise): {names}")
    print(f"{unexplained} unexplained differences")
    return 1 if unexplained else 0


if __name__ == "__main__":
    sys.exit(main())
