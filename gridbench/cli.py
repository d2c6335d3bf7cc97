"""The ``gridbench`` command line: run | planners | suites | show | leaderboard | train.

Every user error ends with one line on stderr (``gridbench: error: ...``) and exit code 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections import Counter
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
    run.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes, or Ray tasks at a time (default: 1; with Ray, every CPU)",
    )
    _add_executor(run)
    run.add_argument(
        "--db", default=None, help="results database (default: results.sqlite, or $GRIDBENCH_DB)"
    )
    run.add_argument("--seed", type=int, default=None, help="override the suite's seed")
    _add_maps_dir(run)
    run.add_argument(
        "--checkpoint",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="use this checkpoint for learned planner NAME (repeatable)",
    )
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
        help="run planners in this process, or with Ray in the Ray worker processes "
        "(debugging, or throughput: no time, memory or crash isolation)",
    )

    sub.add_parser("planners", help="list planners and whether they are available")

    suites = sub.add_parser("suites", help="list suites")
    suites.add_argument("--dir", default="suites", help="folder to search (default: suites)")

    show = sub.add_parser("show", help="describe a suite and optionally draw some of its maps")
    show.add_argument("suite", help="suite YAML file")
    show.add_argument("--png", default=None, help="write a PNG of the first maps here")
    show.add_argument("--count", type=int, default=6, help="maps in the PNG (default: 6)")
    show.add_argument("--planner", default=None, help="draw this planner's paths too")
    show.add_argument(
        "--scenario",
        default=None,
        help="draw only this scenario: its index in the suite, or its id",
    )
    _add_maps_dir(show)

    board = sub.add_parser(
        "leaderboard", help="write the leaderboard (Markdown, HTML, plots, CSV) from a database"
    )
    board.add_argument(
        "--db", default=None, help="results database (default: results.sqlite, or $GRIDBENCH_DB)"
    )
    board.add_argument("--out", default="leaderboard", help="output folder (default: leaderboard)")
    board.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default: 0)")

    train = sub.add_parser("train", help="train a learned planner (dqn, p-dqn, n-dqn, pn-dqn)")
    train.add_argument(
        "model", help="dqn, p-dqn, n-dqn or pn-dqn; several, comma-separated, make a sweep"
    )
    train.add_argument("--suite", required=True, help="suite YAML file: its map distribution")
    train.add_argument("--steps", type=int, default=None, help="environment steps in all")
    train.add_argument("--obs", choices=["grid", "image"], default="grid", help="observation")
    train.add_argument("--seed", type=int, default=0, help="training seed (default: 0)")
    train.add_argument(
        "--seeds",
        default=None,
        metavar="S,S,...",
        help="train each model once per seed (a sweep; seed 0 is the checkpoint run uses)",
    )
    train.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="trainings at once in a sweep (default: one per core, one thread each)",
    )
    _add_executor(train)
    train.add_argument("--device", default="cpu", help="torch device (default: cpu)")
    train.add_argument(
        "--paper",
        action="store_true",
        help="paper-exact loop: 1 environment, 1 gradient step of 32 per step (slow)",
    )
    train.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="change a setting of the model's config, e.g. --set depth=false (repeatable)",
    )
    train.add_argument("--out", default=None, help="checkpoint file (default: where run looks)")
    train.add_argument("--restart", action="store_true", help="ignore a saved training state")
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _add_executor(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--executor",
        choices=["local", "ray"],
        default="local",
        help="local worker processes (default), or Ray tasks (pip install 'gridbench[ray]')",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="a running Ray cluster (host:port from `ray start --head`, or 'auto'); "
        "default: a local Ray instance for this run",
    )


def _add_maps_dir(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--maps-dir",
        action="append",
        default=[],
        metavar="DIR",
        help="folder for the suite's map files (repeatable; after the suite's own folder, "
        "before $GRIDBENCH_MAPS)",
    )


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
    if args.command == "leaderboard":
        return cmd_leaderboard(args)
    if args.command == "train":
        return cmd_train(args)
    raise GridbenchError(f"unknown command {args.command!r}")


def cmd_run(args: argparse.Namespace) -> int:
    from gridbench import registry
    from gridbench.metrics import summarize
    from gridbench.runner import run_suite
    from gridbench.store import Store, default_db
    from gridbench.suite import load_suite
    from gridbench.workers import Limits

    if args.workers is not None and args.workers < 1:
        raise GridbenchError(f"--workers must be at least 1, got {args.workers}")
    if args.executor == "ray":
        from gridbench.ray_executor import import_ray

        import_ray()  # without Ray: one line that says how to install it
    elif args.ray_address:
        raise GridbenchError("--ray-address needs --executor ray")
    if not args.grace >= 0:
        raise GridbenchError(f"--grace must be >= 0, got {args.grace}")
    if not args.memory_limit_mb >= 0:
        raise GridbenchError(f"--memory-limit-mb must be >= 0, got {args.memory_limit_mb}")
    suite = load_suite(args.suite, maps_dirs=args.maps_dir)
    if args.seed is not None:
        if args.seed < 0:
            raise GridbenchError(f"--seed must be >= 0, got {args.seed}")
        suite = suite.with_seed(args.seed)
    suite = _with_checkpoints(suite, args.checkpoint)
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
            workers=args.workers if args.executor == "ray" else args.workers or 1,
            progress=False if args.no_progress else None,
            isolate=not args.in_process,
            limits=limits,
            executor=args.executor,
            ray_address=args.ray_address,
        )
        results = {o.planner: store.results(o.run_id) for o in outcomes}
    summaries = [summarize(name, rows, seed=suite.seed) for name, rows in results.items()]
    print(
        f"suite {suite.name} ({suite.path}, hash {suite.hash}, seed {suite.seed}, "
        f"{suite.count} scenarios) -> {db}"
    )
    if suite.source_report() is not None:
        print(f"  maps: {suite.source_report().describe()}")
    for o in outcomes:
        if o.skipped:
            print(f"  {o.planner}: {o.skipped} results already in the database, {o.new} new")
    print(format_summary(summaries))
    for name, rows in results.items():
        reasons = Counter(r["reason"] for r in rows if not r["success"])
        if reasons:
            reason, n = reasons.most_common(1)[0]
            print(f"  {name}: most common failure ({n} of {len(rows)}): {reason}")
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


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from gridbench.store import default_db

    try:  # pandas and matplotlib come with the `leaderboard` extra
        import matplotlib  # noqa: F401

        from gridbench.leaderboard import generate
    except ImportError as exc:
        raise GridbenchError(
            f"gridbench leaderboard needs pandas and matplotlib ({exc}); "
            "install them with: pip install 'gridbench[leaderboard]'"
        ) from None
    db = args.db or default_db()
    board = generate(db, args.out, seed=args.seed)
    runs = sum(len(s.entries) for s in board.sections)
    print(f"wrote {args.out}/ from {db}: {len(board.sections)} suites, {runs} planner runs")
    return 0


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
        if s.maps is not None:
            # Reads no map file: the maps may not be here (see --maps-dir).
            count = ".scen" if s.requested_count is None else str(s.requested_count)
            n = len(s.maps.files)  # entries: a folder or glob may stand for several maps
            size = f"{n} map{'' if n == 1 else 's'}"
            print(
                f"{str(path):32s} {s.name:16s} {s.source:8s} {size:>9s} "
                f"{count:>6s} scenarios  {s.description}"
            )
            continue
        size = f"{s.height}x{s.width}"
        print(
            f"{str(path):32s} {s.name:16s} {s.generator:8s} {size:>9s} "
            f"{s.count:6d} scenarios  {s.description}"
        )
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from gridbench.suite import load_suite

    suite = load_suite(args.suite, maps_dirs=args.maps_dir)
    scenarios = suite.scenarios()
    optima = [s.optimal for s in scenarios]
    blocked = [float(s.grid.mean()) for s in scenarios]
    print(f"suite:       {suite.name} ({suite.path})")
    print(f"description: {suite.description}")
    print(f"hash:        {suite.hash}   seed: {suite.seed}")
    print(f"maps:        {suite.describe_maps()}")
    if suite.source_report() is not None:
        print(f"             {suite.source_report().describe()}")
        shapes = sorted({m.grid.shape for m in suite.map_files()})
        sizes = ", ".join(f"{h}x{w}" for h, w in shapes[:6]) + (", ..." if len(shapes) > 6 else "")
        print(f"             sizes {sizes}")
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
    if args.scenario is not None:
        chosen = [_pick_scenario(scenarios, args.scenario)]
        s = chosen[0]
        octile = "" if s.octile_optimal is None else f", .scen octile length {s.octile_optimal}"
        print(
            f"scenario:    #{s.index} id {s.id} ({s.source}): start {s.start}, goal {s.goal}, "
            f"BFS optimum {s.optimal}{octile}"
        )
    else:
        chosen = scenarios[: max(1, args.count)]
    if args.png:
        _write_png(suite, chosen, args.png, args.planner)
        print(f"wrote {args.png}")
    return 0


def _pick_scenario(scenarios: Sequence, wanted: str):
    """The scenario with index ``wanted`` (digits) or id ``wanted``."""
    if wanted.isdigit():
        index = int(wanted)
        for s in scenarios:
            if s.index == index:
                return s
        raise GridbenchError(f"--scenario: no scenario #{index} (the suite has {len(scenarios)})")
    for s in scenarios:
        if s.id == wanted:
            return s
    raise GridbenchError(f"--scenario: no scenario with id {wanted!r} in this suite")


def _write_png(suite, scenarios, out: str, planner_name: str | None) -> None:
    from gridbench.render import tile, write_png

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
    images = [_draw_scenario(s, p) for s, p in zip(scenarios, paths, strict=True)]
    parent = Path(out).parent
    if not parent.exists():
        raise GridbenchError(f"{out}: folder {parent} does not exist")
    write_png(out, tile(images, columns=min(3, len(images))))


def _draw_scenario(scenario, path):
    """``draw_map`` of one scenario; on big maps (cells under 4 px) start and goal get rings
    large enough to be seen."""
    import cv2

    from gridbench import render

    grid = scenario.grid
    px = max(1, round(render.TARGET_PX / max(grid.shape)))
    image = render.draw_map(grid, scenario.start, scenario.goal, path, cell_px=px)
    if px < 4:
        radius = max(5, 3 * px)
        for (r, c), colour in ((scenario.start, render.START), (scenario.goal, render.GOAL)):
            centre = (c * px + px // 2, r * px + px // 2)
            cv2.circle(image, centre, radius, colour, 2, cv2.LINE_AA)
    return image


def _pairs(values: Sequence[str], option: str) -> dict[str, str]:
    out = {}
    for value in values:
        key, sep, rest = value.partition("=")
        if not sep or not key.strip() or not rest.strip():
            raise GridbenchError(f"{option} wants NAME=VALUE, got {value!r}")
        out[key.strip()] = rest.strip()
    return out


def _with_checkpoints(suite, values: Sequence[str]):
    """``--checkpoint NAME=PATH``: merged into planner NAME's config from the suite."""
    from dataclasses import replace

    pairs = _pairs(values, "--checkpoint")
    if not pairs:
        return suite
    config = {name: dict(cfg) for name, cfg in suite.planner_config.items()}
    for name, path in pairs.items():
        if not Path(path).is_file():
            raise GridbenchError(f"--checkpoint {name}={path}: file not found")
        config.setdefault(name, {})["checkpoint"] = str(Path(path).resolve())
    return replace(suite, planner_config=config)


def cmd_train(args: argparse.Namespace) -> int:
    from gridbench.suite import load_suite

    try:
        from planners.dqn.config import FAST, config_from
        from planners.dqn.train import train
    except ImportError as exc:
        raise GridbenchError(f"training needs the learn extra (torch): {exc}") from None
    if args.steps is not None and args.steps < 1:
        raise GridbenchError(f"--steps must be at least 1, got {args.steps}")
    if args.seed < 0:
        raise GridbenchError(f"--seed must be >= 0, got {args.seed}")
    suite = load_suite(args.suite)
    overrides: dict = {} if args.paper else dict(FAST)
    overrides.update(_pairs(args.set, "--set"))
    if args.steps is not None:
        overrides["total_steps"] = args.steps
    models = [m.strip() for m in args.model.split(",") if m.strip()]
    seeds = [args.seed] if args.seeds is None else _seeds(args.seeds)
    for model in models:
        config_from(model, overrides)  # every model and setting checked before anything runs
    if args.ray_address and args.executor != "ray":
        raise GridbenchError("--ray-address needs --executor ray")
    if len(models) * len(seeds) > 1 or args.executor == "ray":
        return _train_sweep(args, suite, models, seeds, overrides)
    config = config_from(models[0], overrides)
    result = train(
        config,
        suite,
        observation=args.obs,
        seed=seeds[0],
        device=args.device,
        out=args.out,
        restart=args.restart,
        progress=False if args.no_progress else None,
    )
    if result.resumed_from:
        print(f"resumed at step {result.resumed_from}")
    m = result.metrics
    print(
        f"{config.model} ({args.obs}) trained {result.steps} steps on {suite.name}: "
        f"held-out success {m['eval_success']:.3f}, accuracy {m['eval_accuracy']:.3f} -> "
        f"{result.path} (curves {result.curves})"
    )
    return 0


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise GridbenchError(
            f"--seeds must be integers separated by commas, got {text!r}"
        ) from None
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise GridbenchError(f"--seeds must be distinct integers >= 0, got {text!r}")
    return seeds


def _train_sweep(args, suite, models: list[str], seeds: list[int], overrides: dict) -> int:
    from planners.dqn.sweep import TrainJob, run_sweep

    if args.out:
        raise GridbenchError("--out names one checkpoint; a sweep writes each to its default path")
    if args.device != "cpu":
        raise GridbenchError("training runs on the CPU in this version; use --device cpu")
    if args.jobs is not None and args.jobs < 1:
        raise GridbenchError(f"--jobs must be at least 1, got {args.jobs}")
    if args.executor == "ray":
        from gridbench.ray_executor import import_ray

        import_ray()
    jobs = [
        TrainJob(m, str(suite.path), args.obs, s, overrides, restart=args.restart, index=i)
        for i, (m, s) in enumerate((m, s) for m in models for s in seeds)
    ]
    print(f"training {len(jobs)} jobs ({', '.join(models)} x seeds {seeds}) on {args.executor}")
    outcomes = run_sweep(
        jobs,
        executor=args.executor,
        workers=args.jobs,
        threads=int(overrides["threads"]) if "threads" in overrides else None,
        address=args.ray_address,
        report=lambda outcome: print(outcome.line(), flush=True),
    )
    failed = [o for o in outcomes if not o.ok]
    print(f"{len(outcomes) - len(failed)} of {len(outcomes)} trainings finished")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
