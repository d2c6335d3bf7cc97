"""OMPL geometric planners (ompl:<Name>) on the grid's continuous relaxation, edges checked exactly.

One adapter, ``OMPLPlanner``, runs any geometric planner that the installed OMPL binds, chosen by
name; ``family`` registers them all as ``ompl:<Name>`` (entry point ``ompl:*``).

The continuous relaxation
    An H x W grid becomes the square [0, W] x [0, H] (x = column, y = row): cell (r, c) is the
    closed unit square [c, c+1] x [r, r+1], and start and goal are cell centres. A point or a
    straight segment *touches* every cell whose closed square it meets, so a point on a cell edge
    touches both cells and a segment through a cell corner touches all four cells around it. A
    state is valid iff every cell it touches is free; a motion (a straight segment) is valid iff
    every cell it touches is free. The motion validator walks exactly those cells, row band by
    row band (``segment_is_free``, compiled with numba); nothing is sampled at a resolution, so
    no path clips an obstacle corner or squeezes diagonally between two blocked cells. Every
    boundary test is widened by ``EPS`` (1e-9 cells) so that rounding can only make the check
    stricter, never looser.

Result conversion
    The solution polyline becomes the 4-connected cell path it traverses (``polyline_cells``): a
    grid walk along each segment that, where the segment passes through a cell corner, inserts
    the orthogonal step through a free side cell (both side cells are free by the validator's
    rule). The path is valid by construction, and the runner validates it anyway. ``info`` keeps
    the continuous length, the simplified length, the time to the first exact solution and OMPL's
    status; ``samples`` is the number of states in the planner's graph (OMPL's "graph states").

Modes
    ``first`` (default) stops at the first exact solution: non-optimising planners stop there
    anyway, and optimising ones are told that any cost is good enough (an infinite cost
    threshold). ``anytime`` lets optimising planners (OMPL's "Can optimize solutions: Yes") go on
    improving until the time limit: the first phase stops at the first solution, which times it,
    and a second ``solve`` call on the same planner continues the search. An approximate solution
    is never a success.

Seeding
    OMPL's random generators are seeded from one process-global seed generator. In this OMPL
    (2.0.1), ``ompl.util.RNG.setSeed`` may be called again after sampling has started: it reseeds
    the seed generator (and logs an error, which is silenced here), so every generator created
    after it is determined by the new seed. ``plan()`` therefore seeds OMPL from ``rng`` and only
    then builds the state space, the planner and the simplifier, so the same (seed, planner,
    scenario) gives the same path in any process and after any number of earlier queries. Since
    the seed is process-global, concurrent ``plan()`` calls from threads are serialized by a lock
    (the runner uses processes). A planner configuration whose result depends on timing (the
    ``anytime`` mode, or a solve that hits the time limit) is not repeatable, seed or not.

Quiet
    OMPL's log is silenced unless ``log_level`` says otherwise. The callbacks OMPL calls hold only
    numpy arrays and counters, never an OMPL object, and every OMPL object lives inside one
    ``plan()`` call, so no reference cycle runs through C++ and nanobind reports no leaks at exit.

Listing the family reads the planner names from the stubs that the OMPL wheel ships
(``ompl/_ompl/geometric.pyi``, generated from the compiled module) without importing ompl; ompl
is imported when a planner is made. Without ompl installed this module fails to import, so the
registry shows ``ompl:*`` as unavailable and the other planners still run.
"""

from __future__ import annotations

import ast
import difflib
import importlib.util
import math
import re
import threading
import time
import types
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from gridbench.api import Budget, Cell, PlanResult, Problem
from gridbench.errors import GridbenchError


def _find_ompl() -> Path | None:
    """The folder of the installed ompl package, found without importing it."""
    try:
        spec = importlib.util.find_spec("ompl")
    except (ImportError, ValueError):  # blocked by an import hook, or a broken sys.modules entry
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


_OMPL_DIR = _find_ompl()
if _OMPL_DIR is None:
    raise ImportError("ompl is not installed (pip install 'gridbench[ompl]')")

#: How much wider than exact every boundary test is, in cells: rounding may only make a check
#: stricter. A path that passes within EPS of a blocked cell is rejected.
EPS = 1e-9

#: Geometric planners that the wheel binds but that cannot work on these problems, and why.
#: They are left out of ``names()``; ``make`` refuses them with the reason.
UNSUPPORTED: dict[str, str] = {}

MODES = ("first", "anytime")
LOG_LEVELS = ("none", "error", "warn", "info", "debug")

#: Planners whose getPlannerData must not be called, and why; their ``samples`` is the number of
#: state validity checks instead (they check every state they sample).
NO_PLANNER_DATA: dict[str, str] = {
    "BITstar": "its getPlannerData keeps every vertex, and with it the space information, alive "
    "until the process exits (a function-static set in BIT*'s ImplicitGraph)",
}

#: set/get pairs on planner classes that are not planning parameters.
_NOT_PARAMS = {"Name", "ProblemDefinition", "ProjectionEvaluator"}

# OMPL's seed and log level are process-global: one plan() at a time per process.
_LOCK = threading.Lock()


# --------------------------------------------------------------------------------------------
# The exact geometry: pure Python here, compiled with numba on first use (``_kernels``).
# --------------------------------------------------------------------------------------------


def _row_span(x0: float, y0: float, x1: float, y1: float, r: int, width: int) -> tuple[int, int]:
    """Columns ``(lo, hi)`` of row ``r`` that the closed segment touches; ``lo > hi`` if none."""
    dy = y1 - y0
    if dy == 0.0:
        if y0 < r - EPS or y0 > r + 1 + EPS:
            return 1, 0
        ta = 0.0
        tb = 1.0
    else:
        ta = (r - EPS - y0) / dy
        tb = (r + 1 + EPS - y0) / dy
        if ta > tb:
            ta, tb = tb, ta
        ta = max(ta, 0.0)
        tb = min(tb, 1.0)
        if ta > tb:
            return 1, 0
    xa = x0 + ta * (x1 - x0)
    xb = x0 + tb * (x1 - x0)
    if xa > xb:
        xa, xb = xb, xa
    lo = max(int(math.ceil(xa - EPS)) - 1, 0)
    hi = min(int(math.floor(xb + EPS)), width - 1)
    return lo, hi


def _segment_is_free(blocked: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> bool:
    """Whether every cell the closed segment (x0, y0)-(x1, y1) touches is free (and in bounds)."""
    height, width = blocked.shape
    for v, side in ((x0, width), (x1, width), (y0, height), (y1, height)):
        if not (0.0 <= v <= side):  # also false for NaN
            return False
    r_lo = max(int(math.ceil(min(y0, y1) - EPS)) - 1, 0)
    r_hi = min(int(math.floor(max(y0, y1) + EPS)), height - 1)
    for r in range(r_lo, r_hi + 1):
        lo, hi = _row_span(x0, y0, x1, y1, r, width)
        for c in range(lo, hi + 1):
            if blocked[r, c]:
                return False
    return True


def _point_is_free(blocked: np.ndarray, x: float, y: float) -> bool:
    """Whether every cell the point (x, y) touches is free (and the point is in bounds)."""
    return _segment_is_free(blocked, x, y, x, y)


def _polyline_is_free(blocked: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> bool:
    """Whether every vertex and segment of the polyline is free."""
    if len(xs) == 0:
        return False
    if not _segment_is_free(blocked, xs[0], ys[0], xs[0], ys[0]):
        return False
    for i in range(len(xs) - 1):
        if not _segment_is_free(blocked, xs[i], ys[i], xs[i + 1], ys[i + 1]):
            return False
    return True


def _cell_index(v: float, side: int) -> int:
    """The cell coordinate of a point coordinate: floor, kept inside [0, side - 1]."""
    return min(max(int(math.floor(v)), 0), side - 1)


def _polyline_cells(blocked: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """The 4-connected cells a polyline traverses, as a (k, 2) array of (row, col).

    A grid walk per segment from the cell of its start point to the cell of its end point, one
    unit step at a time, taking the step whose grid line the segment crosses first. Where the
    segment passes through a corner, or rounding makes the first crossing ambiguous, the step
    goes through a free cell if either choice is free.
    """
    height, width = blocked.shape
    n = len(xs)
    total = 1
    for i in range(n - 1):
        total += abs(_cell_index(xs[i + 1], width) - _cell_index(xs[i], width))
        total += abs(_cell_index(ys[i + 1], height) - _cell_index(ys[i], height))
    out = np.empty((total, 2), dtype=np.int64)
    cx = _cell_index(xs[0], width)
    cy = _cell_index(ys[0], height)
    out[0, 0] = cy
    out[0, 1] = cx
    k = 1
    for i in range(n - 1):
        x0 = xs[i]
        y0 = ys[i]
        dx = xs[i + 1] - x0
        dy = ys[i + 1] - y0
        ex = _cell_index(xs[i + 1], width)
        ey = _cell_index(ys[i + 1], height)
        nx = abs(ex - cx)
        ny = abs(ey - cy)
        sx = 1 if ex > cx else -1
        sy = 1 if ey > cy else -1
        # t (0..1 along the segment) of the next vertical / horizontal grid line crossed.
        tmx = math.inf
        tdx = math.inf
        if nx > 0:
            tdx = 1.0 / abs(dx)
            tmx = ((cx + 1 - x0) if sx > 0 else (x0 - cx)) * tdx
        tmy = math.inf
        tdy = math.inf
        if ny > 0:
            tdy = 1.0 / abs(dy)
            tmy = ((cy + 1 - y0) if sy > 0 else (y0 - cy)) * tdy
        while nx + ny > 0:
            step_x = nx > 0 and (ny == 0 or tmx < tmy)
            if nx > 0 and ny > 0:
                x_free = not blocked[cy, cx + sx]
                y_free = not blocked[cy + sy, cx]
                if step_x and not x_free and y_free:
                    step_x = False
                elif not step_x and not y_free and x_free:
                    step_x = True
            if step_x:
                cx += sx
                nx -= 1
                tmx += tdx
            else:
                cy += sy
                ny -= 1
                tmy += tdy
            out[k, 0] = cy
            out[k, 1] = cx
            k += 1
    return out


@dataclass(frozen=True)
class _Kernels:
    """The geometry above, compiled."""

    segment_is_free: Any
    point_is_free: Any
    polyline_is_free: Any
    polyline_cells: Any


@cache
def _kernels() -> _Kernels:
    """The geometry compiled with numba (imported here, so that listing planners stays light).

    Each kernel is compiled from the module-level Python function of the same name, which stays
    the pure-Python reference; the compiled copies call each other through their own namespace.
    """
    import numba

    namespace = dict(globals())
    compiled = {}
    for func in (_cell_index, _row_span, _segment_is_free, _point_is_free, _polyline_is_free,
                 _polyline_cells):
        copy = types.FunctionType(func.__code__, namespace, func.__name__, func.__defaults__)
        copy.__qualname__ = func.__qualname__
        copy.__module__ = func.__module__
        compiled[func.__name__] = namespace[func.__name__] = numba.njit(cache=True, nogil=True)(
            copy
        )
    return _Kernels(
        segment_is_free=compiled["_segment_is_free"],
        point_is_free=compiled["_point_is_free"],
        polyline_is_free=compiled["_polyline_is_free"],
        polyline_cells=compiled["_polyline_cells"],
    )


# --------------------------------------------------------------------------------------------
# Which planners the installed OMPL binds.
# --------------------------------------------------------------------------------------------


@cache
def bound_planners() -> tuple[str, ...]:
    """Every geometric planner class the installed OMPL binds (subclasses of base.Planner).

    Read from the wheel's stub ``_ompl/geometric.pyi`` without importing ompl; where the wheel
    ships no stub, ompl.geometric is imported and inspected instead.
    """
    stub = _OMPL_DIR / "_ompl" / "geometric.pyi"
    if not stub.is_file():
        return _imported_planners()
    tree = ast.parse(stub.read_text(encoding="utf-8"))
    bases = {
        node.name: [ast.unparse(base) for base in node.bases]
        for node in tree.body
        if isinstance(node, ast.ClassDef)
    }
    found: set[str] = set()
    grew = True
    while grew:  # a planner is a class whose base is base.Planner or a planner (PRMstar < PRM)
        grew = False
        for name, parents in bases.items():
            if name not in found and any(
                p.endswith("base.Planner") or p in found for p in parents
            ):
                found.add(name)
                grew = True
    return tuple(sorted(n for n in found if not n.startswith("_")))


def _imported_planners() -> tuple[str, ...]:
    import ompl.base as ob
    import ompl.geometric as og

    return tuple(
        sorted(
            name
            for name, obj in vars(og).items()
            if isinstance(obj, type) and issubclass(obj, ob.Planner) and not name.startswith("_")
        )
    )


def names() -> list[str]:
    """The planners offered as ``ompl:<Name>``: every bound one not in ``UNSUPPORTED``."""
    return [name for name in bound_planners() if name not in UNSUPPORTED]


# --------------------------------------------------------------------------------------------
# Configuration.
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OMPLConfig:
    """Settings of an OMPL planner (the registry's ``**config``; the suite's ``planners:``)."""

    mode: str = "first"
    """``first``: stop at the first exact solution; ``anytime``: optimising planners improve
    their solution until the time limit."""
    simplify: bool = True
    """Shorten the solution with OMPL's PathSimplifier (as OMPL's own benchmarks do)."""
    time_margin: float = 0.1
    """Fraction of the query's time limit kept back: the search stops at (1 - time_margin) x
    time_s, simplification at (1 - time_margin / 4) x time_s, so plan() returns in time."""
    log_level: str = "none"
    """OMPL's log level while planning: none, error, warn, info or debug."""
    params: dict[str, Any] = field(default_factory=dict)
    """Planner parameters: every other key, the planner's setter in snake_case (``range`` calls
    setRange, ``goal_bias`` setGoalBias, ``rewire_factor`` setRewireFactor, ...)."""


_ADAPTER_KEYS = ("mode", "simplify", "time_margin", "log_level")


def _snake(camel: str) -> str:
    """``GoalBias`` -> ``goal_bias``, ``DelayCC`` -> ``delay_cc``, ``KNearest`` -> ``k_nearest``."""
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])", "_", camel).lower()


def planner_parameters(planner_class: type) -> dict[str, str]:
    """The parameters a planner class takes, snake_case name -> setter name: its ``setX``
    methods that have a matching ``getX``."""
    out = {}
    for attr in dir(planner_class):
        if attr.startswith("set") and len(attr) > 3 and attr[3].isupper():
            suffix = attr[3:]
            if suffix not in _NOT_PARAMS and hasattr(planner_class, "get" + suffix):
                out[_snake(suffix)] = attr
    return dict(sorted(out.items()))


def _parse_config(name: str, config: dict[str, Any]) -> OMPLConfig:
    """Check ``config`` for ``ompl:<name>``; GridbenchError names the key or value at fault."""
    planner = f"ompl:{name}"
    mode = config.get("mode", "first")
    if mode not in MODES:
        raise GridbenchError(
            f"config key 'mode' for planner {planner!r} must be one of {', '.join(MODES)}, "
            f"got {mode!r}"
        )
    simplify = config.get("simplify", True)
    if not isinstance(simplify, bool):
        raise GridbenchError(
            f"config key 'simplify' for planner {planner!r} must be true or false, "
            f"got {simplify!r}"
        )
    margin = config.get("time_margin", 0.1)
    if isinstance(margin, bool) or not isinstance(margin, int | float) or not 0 <= margin < 1:
        raise GridbenchError(
            f"config key 'time_margin' for planner {planner!r} must be a number in [0, 1), "
            f"got {margin!r}"
        )
    log_level = config.get("log_level", "none")
    if log_level not in LOG_LEVELS:
        raise GridbenchError(
            f"config key 'log_level' for planner {planner!r} must be one of "
            f"{', '.join(LOG_LEVELS)}, got {log_level!r}"
        )
    params = {k: v for k, v in config.items() if k not in _ADAPTER_KEYS}
    return OMPLConfig(
        mode=mode,
        simplify=simplify,
        time_margin=float(margin),
        log_level=log_level,
        params=params,
    )


# --------------------------------------------------------------------------------------------
# The adapter.
# --------------------------------------------------------------------------------------------


def _log_levels() -> dict[str, Any]:
    from ompl import util as ou

    levels = ou.LogLevel
    return {
        "none": levels.LOG_NONE,
        "error": levels.LOG_ERROR,
        "warn": levels.LOG_WARN,
        "info": levels.LOG_INFO,
        "debug": levels.LOG_DEBUG,
    }


@cache
def _motion_validator_class() -> type:
    """The exact grid motion validator (a class made on first use: its base comes from ompl)."""
    from ompl import base as ob

    class GridMotionValidator(ob.MotionValidator):
        """A motion is valid iff every cell its closed segment touches is free."""

        def __init__(self, si: Any, grid: np.ndarray, counts: list[int]) -> None:
            super().__init__(si)
            self.grid = grid
            self.counts = counts
            self.segment_is_free = _kernels().segment_is_free

        def checkMotion(self, s1: Any, s2: Any) -> bool:  # noqa: N802 (OMPL's name)
            self.counts[1] += 1
            return self.segment_is_free(self.grid, s1[0], s1[1], s2[0], s2[1])

    return GridMotionValidator


def _state_checker(grid: np.ndarray, counts: list[int]) -> Any:
    """A state is valid iff every cell it touches is free: one byte lookup for a point inside a
    cell, the compiled check for a point on a cell boundary or out of bounds."""
    point_is_free = _kernels().point_is_free
    height, width = grid.shape
    blocked = grid.tobytes()  # row-major, one byte per cell: b"\x01" = blocked
    lo, hi = EPS, 1.0 - EPS

    def is_valid(state: Any) -> bool:
        counts[0] += 1
        x = state[0]
        y = state[1]
        c = int(x)
        r = int(y)
        if lo < x - c < hi and lo < y - r < hi and c < width and r < height:
            return not blocked[r * width + c]
        return point_is_free(grid, x, y)

    return is_valid


def _coordinates(path: Any) -> tuple[np.ndarray, np.ndarray]:
    """The (x, y) vertices of an OMPL PathGeometric, as two float arrays."""
    states = path.getStates()
    xs = np.array([s[0] for s in states], dtype=np.float64)
    ys = np.array([s[1] for s in states], dtype=np.float64)
    return xs, ys


def _unknown_param(planner: str, key: str, known: dict[str, str]) -> GridbenchError:
    options = sorted(known) + list(_ADAPTER_KEYS)
    hint = difflib.get_close_matches(key, options, n=1)
    did_you_mean = f" (did you mean {hint[0]!r}?)" if hint else ""
    return GridbenchError(
        f"unknown config key {key!r} for planner {planner!r}{did_you_mean}; "
        f"known keys: {', '.join(options)}"
    )


class OMPLPlanner:
    """One OMPL geometric planner, chosen by name, on the grid's continuous relaxation."""

    def __init__(self, name: str, config: OMPLConfig | None = None) -> None:
        if name in UNSUPPORTED:
            raise GridbenchError(f"planner 'ompl:{name}' is not supported: {UNSUPPORTED[name]}")
        if name not in bound_planners():
            close = difflib.get_close_matches(name, names(), n=3)
            hint = f"; did you mean {', '.join('ompl:' + c for c in close)}?" if close else ""
            raise GridbenchError(f"unknown OMPL planner {name!r}{hint}")
        import ompl.geometric as og

        self.name = name
        self.config = config or OMPLConfig()
        self._class = getattr(og, name)
        self._log_level = _log_levels()[self.config.log_level]
        setters = planner_parameters(self._class)
        for key in self.config.params:
            if key not in setters:
                raise _unknown_param(f"ompl:{name}", key, setters)
        self._setters = [(key, setters[key], value) for key, value in self.config.params.items()]
        # Check the parameter values and read the planner's specs on a throwaway instance.
        with _LOCK:
            probe = self._probe()
        #: Whether OMPL says the planner optimises its solution (it then runs on in anytime mode).
        self.optimizing = bool(re.search(r"Can optimize solutions:\s*Yes", probe))
        # Compile (or load) the kernels and run OMPL once now, so that the first timed query
        # pays for neither.
        warm = np.zeros((2, 2), dtype=np.bool_)
        self.plan(Problem(warm, (0, 0), (1, 1)), Budget(time_s=1.0), np.random.default_rng(0))

    def _probe(self) -> str:
        from ompl import base as ob
        from ompl import util as ou

        ou.setLogLevel(self._log_level)
        space = ob.RealVectorStateSpace(2)
        space.setBounds(0.0, 1.0)
        si = ob.SpaceInformation(space)
        si.setStateValidityChecker(lambda state: True)
        si.setup()
        start = si.allocState()
        start[0] = start[1] = 0.25
        goal = si.allocState()
        goal[0] = goal[1] = 0.75
        pdef = ob.ProblemDefinition(si)
        pdef.setStartAndGoalStates(start, goal)
        return self._build(si, pdef).printProperties()

    def _build(self, si: Any, pdef: Any) -> Any:
        """The planner on ``si`` for ``pdef``, with the configured parameters, set up."""
        planner = self._class(si)
        planner.setProblemDefinition(pdef)
        try:
            self._apply_params(planner)
        finally:
            # Set up even when a parameter is refused: AORRTC's destructor dereferences what its
            # setup() creates, so an AORRTC that was never set up crashes when it is freed.
            planner.setup()
        return planner

    def _apply_params(self, planner: Any) -> None:
        for key, setter, value in self._setters:
            try:
                getattr(planner, setter)(value)
            except (TypeError, ValueError, RuntimeError) as exc:
                first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise GridbenchError(
                    f"config key {key!r} for planner 'ompl:{self.name}': {value!r} is not "
                    f"accepted by {setter}: {first}"
                ) from None

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        """A path from start to goal on the cells the OMPL solution traverses, or None."""
        t0 = time.perf_counter()
        grid = np.ascontiguousarray(problem.grid, dtype=np.bool_)
        height, width = grid.shape
        for label, (r, c) in (("start", problem.start), ("goal", problem.goal)):
            if not (0 <= r < height and 0 <= c < width):
                raise ValueError(f"{label} {(r, c)} is outside the {height}x{width} grid")
        seed = int(rng.integers(1, 2**31 - 1))
        info: dict[str, Any] = {"planner": self.name, "mode": self.config.mode, "seed": seed}
        if problem.start == problem.goal and not grid[problem.start]:
            info.update(status="start is the goal", first_solution_s=0.0, length=0.0)
            return PlanResult(path=[problem.start], info=info)
        with _LOCK:
            return self._solve(grid, problem.start, problem.goal, budget, seed, t0, info)

    def _solve(
        self,
        grid: np.ndarray,
        start_cell: Cell,
        goal_cell: Cell,
        budget: Budget,
        seed: int,
        t0: float,
        info: dict[str, Any],
    ) -> PlanResult:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        kernels = _kernels()
        height, width = grid.shape
        # Seed first: every OMPL generator made from here on is determined by the seed. The
        # reseeding logs an error ("generation already started"), which is expected here.
        ou.setLogLevel(ou.LogLevel.LOG_NONE)
        ou.RNG.setSeed(seed)
        ou.setLogLevel(self._log_level)

        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, 0.0)
        bounds.setHigh(0, float(width))
        bounds.setLow(1, 0.0)
        bounds.setHigh(1, float(height))
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)
        counts = [0, 0]  # state checks, motion checks
        si.setStateValidityChecker(_state_checker(grid, counts))
        si.setMotionValidator(_motion_validator_class()(si, grid, counts))
        si.setup()
        start = si.allocState()
        start[0] = start_cell[1] + 0.5
        start[1] = start_cell[0] + 0.5
        goal = si.allocState()
        goal[0] = goal_cell[1] + 0.5
        goal[1] = goal_cell[0] + 0.5
        pdef = ob.ProblemDefinition(si)
        pdef.setStartAndGoalStates(start, goal)
        objective = ob.PathLengthOptimizationObjective(si)
        # Any cost is good enough: optimising planners stop at their first exact solution.
        objective.setCostThreshold(ob.Cost(math.inf))
        pdef.setOptimizationObjective(objective)
        planner = self._build(si, pdef)

        margin = self.config.time_margin
        solve_end = t0 + budget.time_s * (1.0 - margin)
        simplify_end = t0 + budget.time_s * (1.0 - margin / 4.0)
        t_solve = time.perf_counter()
        info['setup_s'] = t_solve - t0
        status = planner.solve(
            ob.plannerOrTerminationCondition(
                ob.timedPlannerTerminationCondition(max(solve_end - t_solve, 0.0)),
                ob.exactSolnPlannerTerminationCondition(pdef),
            )
        )
        first_path = None
        if pdef.hasExactSolution():
            info["first_solution_s"] = time.perf_counter() - t0
            if self.config.mode == "anytime" and self.optimizing:
                first_path = og.PathGeometric(pdef.getSolutionPath())
                if pdef.hasOptimizedSolution():
                    # It met the infinite threshold and would outrank every later solution.
                    pdef.clearSolutionPaths()
                objective.setCostThreshold(ob.Cost(0.0))
                remaining = solve_end - time.perf_counter()
                if remaining > 0:
                    status = planner.solve(ob.timedPlannerTerminationCondition(remaining))
        else:
            info["first_solution_s"] = None
        info["solve_s"] = time.perf_counter() - t_solve
        info["status"] = status.asString()
        info["state_checks"], info["motion_checks"] = counts
        t_data = time.perf_counter()
        if self.name in NO_PLANNER_DATA:
            samples = counts[0]
        else:
            data = ob.PlannerData(si)
            planner.getPlannerData(data)
            samples = int(data.numVertices())
            del data
        info['data_s'] = time.perf_counter() - t_data

        path = pdef.getSolutionPath() if pdef.hasExactSolution() else None
        if first_path is not None and (path is None or first_path.length() < path.length()):
            path = first_path
        if path is None:
            info["length"] = None
            return PlanResult(path=None, samples=samples, info=info)
        xs, ys = _coordinates(path)
        info["length"] = float(path.length())
        info["simplified_length"] = None
        if self.config.simplify:
            t_simplify = time.perf_counter()
            remaining = simplify_end - t_simplify
            if remaining > 0:
                shorter = og.PathGeometric(path)
                og.PathSimplifier(si).simplify(shorter, remaining, False)
                sx, sy = _coordinates(shorter)
                # The validator is exact, so the simplifier cannot break the path; keep the
                # check anyway, it costs a few microseconds.
                if kernels.polyline_is_free(grid, sx, sy):
                    xs, ys = sx, sy
                    info["simplified_length"] = float(shorter.length())
            info["simplify_s"] = time.perf_counter() - t_simplify
        cells = kernels.polyline_cells(grid, xs, ys)
        info['end'] = time.perf_counter()
        path_cells = list(zip(cells[:, 0].tolist(), cells[:, 1].tolist()))
        return PlanResult(path=path_cells, samples=samples, info=info)


def make(name: str, **config: Any) -> OMPLPlanner:
    """The OMPL planner ``name`` (``RRTConnect``, ...) with ``config`` (see OMPLConfig)."""
    return OMPLPlanner(name, _parse_config(name, config))


class _Family:
    """The ``ompl:*`` registry family: every supported geometric planner of the installed OMPL."""

    def names(self) -> list[str]:
        return names()

    def make(self, name: str, **config: Any) -> OMPLPlanner:
        return make(name, **config)


#: The registry's family entry point (``ompl:* = planners.ompl:family``).
family = _Family()
