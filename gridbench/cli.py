"""The ``gridbench`` command line: run | planners | suites | show.

Every user error ends with one line on stderr (``gridbench: error: ...``) and exit code 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from gridbench.errors import GridbenchError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own errors: one line, exit 2
        self.exit(2, f"gridbench: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gridbench", description="Benchmark path planners on grid maps.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run planners on a suite and store the results")
    run.add_argument("suite", help="suite YAML file")
    run.add_argument(
        "--planners", default="all", help="'all' or comma-separated names (default: all)"
    )
    run.add_argument("--workers", type=int, default=1, help="worker processes (1 = in-process)")
    run.add_argument(
        "--db", default=None, help="results database (default: results.sqlite, or $GRIDBENCH_DB)"
    )
    run.add_argument("--seed", type=int, default=None, help="override the suite's seed")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument(
        "--grace",
        type=float,
        default=1.0,
        help="seconds past the suite's time limit before a query is killed (default: 1)",
    )
    run.add_argument(
        "--memory-limit-mb",
        type=float,
        default=4096,
        help="resident memory per worker before it is killed; 0 = no limit (default: 4096)",
    )
    run.add_argument(
        "--in-process",
        action="store_true",
        help="run planners in this process (debugging: no time, memory or crash isolation)",
    )

    sub.add_parser("planners", help="list planners and whether they are available")

    suites = sub.add_parser("suites", help="list suites")
    suites.add_argument("--dir", default="suites", help="folder to search (default: suites)")

    show = sub.add_parser("show", help="describe a suite and optionally draw some of its maps")
    show.add_argument("suite", help="suite YAML file")
    show.add_argument("--png", default=None, help="write a PNG of the first maps here")
    show.add_argument("--count", type=int, default=6, help="maps in the PNG (default: 6)")
    show.add_argument("--planner", default=None, help="draw this planner's paths too")
    return parser


def _stop_on_sigterm(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # SIGTERM stops a run the way Ctrl-C does: what is stored stays, the rerun resumes.
    signal.signal(signal.SIGTERM, _stop_on_sigterm)
    try:
        return _dispatch(args)
    except GridbenchError as exc:
        if args.debug:
            raise
        print(f"gridbench: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print("gridbench: interrupted; results so far are saved, rerun to resume", file=sys.stderr)
        return 130


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "run":
        return cmd_run(args)
    if args.command == "planners":
        return cmd_planners()
    if args.command == "suites":
        return cmd_suites(args)
    if args.command == "show":
        return cmd_show(args)
    raise GridbenchError(f"unknown command {args.command!r}")


def cmd_run(args: argparse.Namespace) -> int:
    from gridbench import registry
    from gridbench.metrics import summarize
    from gridbench.runner import run_suite
    from gridbench.store import Store, default_db
    from gridbench.suite import load_suite
    from gridbench.workers import Limits

    if args.workers < 1:
        raise GridbenchError(f"--workers must be at least 1, got {args.workers}")
    if not args.grace >= 0:
        raise GridbenchError(f"--grace must be >= 0, got {args.grace}")
    if not args.memory_limit_mb >= 0:
        raise GridbenchError(f"--memory-limit-mb must be >= 0, got {args.memory_limit_mb}")
    suite = load_suite(args.suite)
    if args.seed is not None:
        if args.seed < 0:
            raise GridbenchError(f"--seed must be >= 0, got {args.seed}")
        suite = suite.with_seed(args.seed)
    names = registry.resolve(args.planners)
    runnable = []
    for name in names:
        info = registry.check(name)
        if info.available:
            runnable.append(name)
        else:
            print(f"gridbench: skipping {info.error}", file=sys.stderr)
    if not runnable:
        raise GridbenchError(f"no available planner among: {', '.join(names)}")

    db = args.db or default_db()
    limits = Limits(grace_s=args.grace, memory_mb=args.memory_limit_mb or None)
    with Store(db) as store:
        outcomes = run_suite(
            suite,
            runnable,
            store,
            workers=args.workers,
            progress=False if args.no_progress else None,
            isolate=not args.in_process,
            limits=limits,
        )
        summaries = [
            summarize(o.planner, store.results(o.run_id), seed=suite.seed) for o in outcomes
        ]
    print(
        f"suite {suite.name} ({suite.path}, hash {suite.hash}, seed {suite.seed}, "
        f"{suite.count} scenarios) -> {db}"
    )
    for o in outcomes:
        if o.skipped:
            print(f"  {o.planner}: {o.skipped} results already in the database, {o.new} new")
    print(format_summary(summaries))
    return 0


def format_summary(summaries: Sequence) -> str:
    """The summary table: success, accuracy, time median and p95, each with a 95% CI."""
    header = [
        "planner",
        "queries",
        "success [95% CI]",
        "accuracy [95% CI]",
        "time median ms [95% CI]",
        "time p95 ms [95% CI]",
        "failures",
    ]
    rows = []
    for s in summaries:
        ms = "{:.3f}"
        rows.append(
            [
                s.planner,
                str(s.queries),
                s.success.format(),
                s.accuracy.format(),
                _scaled(s.time_median, 1e3).format(ms),
                _scaled(s.time_p95, 1e3).format(ms),
                ", ".join(f"{k}: {v}" for k, v in sorted(s.failures.items())) or "-",
            ]
        )
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = [" | ".join(c.ljust(w) for c, w in zip(header, widths, strict=True))]
    lines.append("-+-".join("-" * w for w in widths))
    lines += [" | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def _scaled(est, factor: float):
    from gridbench.metrics import Estimate

    return Estimate(est.value * factor, est.low * factor, est.high * factor, est.n)


def cmd_planners() -> int:
    from gridbench import registry

    names = registry.names()
    if not names:
        print("no planners registered (is gridbench installed? try `pip install -e .`)")
        return 1
    width = max(len(n) for n in names)
    for name in names:
        info = registry.check(name)
        state = "available" if info.available else f"unavailable ({info.error})"
        print(f"{name.ljust(width)}  {state}  {info.description}")
    return 0


def cmd_suites(args: argparse.Namespace) -> int:
    from gridbench.suite import find_suites, load_suite

    paths = find_suites(args.dir)
    if not paths:
        raise GridbenchError(f"{args.dir}: no suite files (*.yaml) found")
    for path in paths:
        try:
            s = load_suite(path)
        except GridbenchError as exc:
            print(f"{path}  invalid: {exc}")
            continue
        size = f"{s.height}x{s.width}"
        print(
            f"{str(path):32s} {s.name:16s} {s.generator:8s} {size:>9s} "
            f"{s.count:6d} scenarios  {s.description}"
        )
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from gridbench.suite import load_suite

    suite = load_suite(args.suite)
    scenarios = suite.scenarios()
    optima = [s.optimal for s in scenarios]
    blocked = [float(s.grid.mean()) for s in scenarios]
    print(f"suite:       {suite.name} ({suite.path})")
    print(f"description: {suite.description}")
    print(f"hash:        {suite.hash}   seed: {suite.seed}")
    print(f"maps:        {suite.generator} {suite.height}x{suite.width} {suite.params}")
    print(
        f"scenarios:   {len(scenarios)}; BFS optimum min {min(optima)}, "
        f"mean {sum(optima) / len(optima):.2f}, max {max(optima)}"
    )
    print(f"obstacles:   mean fraction {sum(blocked) / len(blocked):.3f}")
    b = suite.budget
    print(
        f"budget:      time {b.time_s} s, max_steps {b.max_steps}, "
        f"train_episodes {b.train_episodes}"
    )
    if args.png:
        _write_png(suite, scenarios[: max(1, args.count)], args.png, args.planner)
        print(f"wrote {args.png}")
    return 0


def _write_png(suite, scenarios, out: str, planner_name: str | None) -> None:
    from gridbench.render import draw_map, tile, write_png

    paths: list = [None] * len(scenarios)
    if planner_name:
        from gridbench import registry
        from gridbench.api import Problem
        from gridbench.runner import query_rng

        planner = registry.make(planner_name, **suite.config_for(planner_name))
        for i, s in enumerate(scenarios):
            res = planner.plan(
                Problem(s.grid, s.start, s.goal),
                suite.budget,
                query_rng(suite.seed, planner_name, s.index),
            )
            paths[i] = res.path
    images = [draw_map(s.grid, s.start, s.goal, p) for s, p in zip(scenarios, paths, strict=True)]
    parent = Path(out).parent
    if not parent.exists():
        raise GridbenchError(f"{out}: folder {parent} does not exist")
    write_png(out, tile(images, columns=min(3, len(images))))


if __name__ == "__main__":
    sys.exit(main())
