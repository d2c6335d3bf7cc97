"""OMPL geometric planners (ompl:<Name>) on the grid's continuous relaxation, edges checked exactly.

One adapter, ``OMPLPlanner``, runs any geometric planner that the installed OMPL binds, chosen by
name; ``family`` registers them as ``ompl:<Name>`` (entry point ``ompl:*``). The names are read,
at run time, from the stub the OMPL wheel ships with its compiled module
(``ompl/_ompl/geometric.pyi``: every subclass of ``base.Planner``), so listing them imports
neither ompl nor numba; ompl is imported when a planner is made. Without ompl this module fails
to import, and the registry shows ``ompl:*`` as unavailable while the other planners still run.
Bound planners that cannot work here are in ``UNSUPPORTED`` (AORRTC) and ``NO_ANYTIME``
(SORRTstar, in anytime mode), each with the reason.

The continuous relaxation
    An H x W grid becomes the square [0, W] x [0, H] (x = column, y = row): cell (r, c) is the
    closed unit square [c, c+1] x [r, r+1], and start and goal are cell centres. A point or a
    straight segment *touches* every cell whose closed square it meets, so a point on a cell edge
    touches both cells and a segment through a cell corner touches all four cells around it. A
    state is valid iff every cell it touches is free; a motion (a straight segment) is valid iff
    every cell it touches is free. The motion validator walks exactly those cells, row band by
    row band (``_segment_is_free``, compiled with numba and called from the Python
    ``checkMotion`` that OMPL calls); nothing is sampled at a resolution, so no path clips an
    obstacle corner or squeezes diagonally between two blocked cells. Every boundary test is
    widened by ``EPS`` (1e-9 cells), so rounding can only make a check stricter, never looser.

Result conversion
    The solution polyline becomes the 4-connected cell path it traverses (``_polyline_cells``):
    a grid walk along each segment that, where the segment passes through a cell corner, inserts
    the orthogonal step through a free side cell (both side cells are free by the validator's
    rule). Under the 8-connected movement models (``Problem.moves``) two axis steps of that walk
    that turn (a -> b -> c with c diagonal to a) become the one diagonal step a -> c where the
    model allows it (``_merge_diagonals``, left to right, which joins as many pairs as any
    choice could): under ``octile`` only if the other side cell (the one the walk did not pass)
    is free, so no step cuts a corner (where the segment passes exactly through a corner both
    side cells are free, so that is always a diagonal); under ``moore`` always. Every cell of
    the path is still one the polyline touches, and its cost under the model is at most that of
    the 4-connected walk. The validator stays the strict one under every model: a segment that
    squeezes between two diagonal obstacles is refused even under ``moore``, where a cell path
    could cut that corner, so ``moore`` paths are valid but may be longer than they need be.
    The path is valid by construction, and the runner validates it anyway. Its cells are
    tuples shared by every path on grids of one shape (``_cell_table``): no new objects per cell.
    ``info`` holds OMPL's status, ``length`` (of the solution polyline), ``simplified_length``,
    ``first_solution_s`` (from the start of ``plan()`` to the first exact solution), ``setup_s``,
    ``solve_s`` and ``simplify_s`` (OMPL's solve() and simplify() calls alone), and the
    validator's ``state_checks`` and ``motion_checks``. ``samples`` is the number of states in
    the planner's graph (OMPL's "graph states"; for a roadmap its milestone count; for BIT*,
    whose planner data must not be read, its validity checks, one per sample); for RRT and
    RRTConnect after an exact solution it is counted from the validator's free motions
    (``GRAPH_FROM_MOTIONS``), which is the same number without copying the graph.

Overhead
    Everything outside OMPL's solve() and simplify() is the adapter's: on random_32x32 it is
    about 40 us a query for RRTConnect (building the planner and problem, reading and converting
    the path), under 10% of the planning time; ``python tests/benchmarks/test_bench_ompl.py``
    measures it.

Modes
    ``first`` (default) stops at the first exact solution: non-optimising planners stop there
    anyway, and optimising ones are told that any cost is good enough (an infinite cost
    threshold). ``anytime`` lets optimising planners (OMPL's "Can optimize solutions: Yes") go on
    improving until the time limit: a first phase stops at the first solution, which times it,
    and a second ``solve`` call continues the same search. Either way the search stops early
    enough (``time_margin``) for plan() to return within the query's limit. An approximate
    solution is never a success.

Seeding
    OMPL's random generators are seeded from one process-global seed generator. In OMPL 2.0.1,
    ``ompl.util.RNG.setSeed`` may be called again after sampling has started: it logs an error
    (silenced here) but reseeds the seed generator, so every generator created after it is
    determined by the new seed (a test checks this). ``plan()`` seeds OMPL from ``rng`` and only
    then creates the planner and the simplifier, so the same (seed, planner, scenario) gives the
    same path in any process, after any earlier queries. The state space and space information
    are reused across queries on grids of one shape (they draw no random numbers). Since the
    seed is process-global, concurrent ``plan()`` calls from threads are serialized by a lock
    (the runner uses processes). A result that depends on timing (anytime mode, a search cut by
    the time limit, PRM's solution-checking thread) does not repeat, seed or not.

Quiet
    OMPL's log is silenced unless ``log_level`` says otherwise. The callbacks hold a grid and
    counters, never an OMPL object, so no reference cycle runs through C++; BIT*'s planner data,
    which OMPL keeps until exit, is never read; the cached OMPL objects are dropped at exit.
    nanobind then finds nothing leaked and prints nothing.
"""

from __future__ import annotations

import ast
import atexit
import difflib
import importlib.util
import math
import operator
import re
import threading
import time
import types
import weakref
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from gridbench.api import Budget, Cell, PlanResult, Problem, parse_config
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
UNSUPPORTED: dict[str, str] = {
    "AORRTC": "in OMPL 2.0.1 its first, straight-line pass rebuilds the path from the wrong "
    "tree when start and goal see each other: the path begins at the goal (often as a single "
    "state) and solve() ends with 'Zero-length path found' (INVALID_GOAL); 45% of the "
    "random_8x8 queries fail that way",
}

MODES = ("first", "anytime")
LOG_LEVELS = ("none", "error", "warn", "info", "debug")

#: Planners whose getPlannerData must not be called, and why; their ``samples`` is the number of
#: state validity checks instead (they check every state they sample).
NO_PLANNER_DATA: dict[str, str] = {
    "BITstar": "its getPlannerData keeps every vertex, and with it the space information, alive "
    "until the process exits (a function-static set in BIT*'s ImplicitGraph)",
}

#: Tree planners whose graph, once they have an exact solution, is its roots (the start, and the
#: goal for a bidirectional tree) plus one state for each motion that passed the validator: each
#: free motion they check during solve() adds its end state, and nothing else adds one. Their
#: ``samples`` is counted so, not read from a PlannerData (a copy of the graph that costs about
#: 15 us a query on 32x32, 6% of RRTConnect's solve); a test compares the two. Not with the
#: ``intermediate_states`` parameter (a motion then adds several states), nor after a failed
#: search (which may stop before the goal is in the tree).
GRAPH_FROM_MOTIONS: dict[str, int] = {"RRTConnect": 2, "RRT": 1}

#: Planners that cannot run in anytime mode, and why (first-solution mode works).
NO_ANYTIME: dict[str, str] = {
    "SORRTstar": "once its solution is the straight line from start to goal (often, on small "
    "maps) the informed set has zero measure and its ordered sampler loops forever, ignoring "
    "the time limit",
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


def _merge_diagonals(blocked: np.ndarray, cells: np.ndarray, corner_cutting: bool) -> np.ndarray:
    """A 4-connected cell path (k, 2) with every turn a -> b -> c (c diagonal to a) made the
    diagonal step a -> c, left to right, where it is legal: always if ``corner_cutting``, else
    only if the other side cell of the diagonal (not b) is free."""
    k = cells.shape[0]
    out = np.empty_like(cells)
    out[0, 0] = cells[0, 0]
    out[0, 1] = cells[0, 1]
    n = 1
    i = 0
    while i < k - 1:
        if i + 2 < k:
            r0 = cells[i, 0]
            c0 = cells[i, 1]
            r2 = cells[i + 2, 0]
            c2 = cells[i + 2, 1]
            if abs(r2 - r0) == 1 and abs(c2 - c0) == 1:
                # The side cells are b = cells[i + 1] and the one opposite it.
                other_r = r0 + r2 - cells[i + 1, 0]
                other_c = c0 + c2 - cells[i + 1, 1]
                if corner_cutting or not blocked[other_r, other_c]:
                    out[n, 0] = r2
                    out[n, 1] = c2
                    n += 1
                    i += 2
                    continue
        out[n, 0] = cells[i + 1, 0]
        out[n, 1] = cells[i + 1, 1]
        n += 1
        i += 1
    return out[:n]


#: ``_path_cell_ids``'s ``diagonals`` code of each movement model.
DIAGONAL_CODES: dict[str, int] = {"4": 0, "octile": 1, "moore": 2}


def _path_cell_ids(
    blocked: np.ndarray, xy: np.ndarray, check: bool, diagonals: int = 0
) -> np.ndarray:
    """``_polyline_cells`` of the polyline ``xy`` (its x coordinates, then its y coordinates) as
    cell ids, ``row * width + col``; none if ``check`` and the polyline is not free.
    ``diagonals`` (``DIAGONAL_CODES``): 0 keeps the 4-connected walk; 1 (``octile``) and 2
    (``moore``) join its turns into diagonal steps with ``_merge_diagonals``."""
    n = len(xy) // 2
    xs = xy[:n]
    ys = xy[n:]
    if check and not _polyline_is_free(blocked, xs, ys):
        return np.empty(0, dtype=np.int64)
    cells = _polyline_cells(blocked, xs, ys)
    if diagonals != 0:
        cells = _merge_diagonals(blocked, cells, diagonals == 2)
    return cells[:, 0] * blocked.shape[1] + cells[:, 1]


@dataclass(frozen=True)
class _Kernels:
    """The geometry above, compiled."""

    segment_is_free: Any
    point_is_free: Any
    polyline_is_free: Any
    polyline_cells: Any
    merge_diagonals: Any
    path_cell_ids: Any


@cache
def _kernels() -> _Kernels:
    """The geometry compiled with numba (imported here, so that listing planners stays light).

    Each kernel is compiled from the module-level Python function of the same name, which stays
    the pure-Python reference; the compiled copies call each other through their own namespace.
    """
    import numba

    namespace = dict(globals())
    compiled = {}
    for func in (
        _cell_index,
        _row_span,
        _segment_is_free,
        _point_is_free,
        _polyline_is_free,
        _polyline_cells,
        _merge_diagonals,
        _path_cell_ids,
    ):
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
        merge_diagonals=compiled["_merge_diagonals"],
        path_cell_ids=compiled["_path_cell_ids"],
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
            if name not in found and any(p.endswith("base.Planner") or p in found for p in parents):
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
    """Fraction of the query's time limit kept back (at least MIN_RESERVE_S) so that plan()
    returns within it: the search stops when the reserve is left, simplification when a quarter
    of it is."""
    log_level: str = "none"
    """OMPL's log level while planning: none, error, warn, info or debug."""
    record_polyline: bool = False
    """Also return the continuous path, as ``info["polyline"]`` = [[x, y], ...] (for audits)."""
    params: dict[str, Any] = field(default_factory=dict)
    """Planner parameters: every other key, the planner's setter in snake_case (``range`` calls
    setRange, ``goal_bias`` setGoalBias, ``rewire_factor`` setRewireFactor, ...)."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(
                f"config key 'mode' must be one of {', '.join(MODES)}, got {self.mode!r}"
            )
        if not 0 <= self.time_margin < 1:
            raise ValueError(
                f"config key 'time_margin' must be a number in [0, 1), got {self.time_margin!r}"
            )
        if self.log_level not in LOG_LEVELS:
            raise ValueError(
                f"config key 'log_level' must be one of {', '.join(LOG_LEVELS)}, "
                f"got {self.log_level!r}"
            )


_ADAPTER_KEYS = ("mode", "simplify", "time_margin", "log_level", "record_polyline")

#: The least time kept back from the time limit, in seconds: planners overrun a stop request by
#: up to ~20 ms (BIT* finishing a batch, PRM joining its threads).
MIN_RESERVE_S = 0.02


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
    """Check ``config`` for ``ompl:<name>``: the adapter's own keys against OMPLConfig (every
    other key is a planner parameter, checked against the planner's setters when it is made);
    ConfigError names the key or value at fault."""
    adapter = {k: v for k, v in config.items() if k in _ADAPTER_KEYS}
    params = {k: v for k, v in config.items() if k not in _ADAPTER_KEYS}
    return parse_config(OMPLConfig, {**adapter, "params": params}, f"ompl:{name}")


# --------------------------------------------------------------------------------------------
# The adapter.
# --------------------------------------------------------------------------------------------


@cache
def _ompl_modules() -> tuple[Any, Any, Any]:
    """ompl.base, ompl.geometric and ompl.util (imported on first use)."""
    from ompl import base, geometric, util

    return base, geometric, util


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
def _validator_class() -> type:
    """The exact grid validator (a class made on first use: its base class comes from ompl)."""
    from ompl import base as ob

    segment_is_free = _kernels().segment_is_free
    point_is_free = _kernels().point_is_free
    lo, hi = EPS, 1.0 - EPS

    class GridValidator(ob.MotionValidator):
        """OMPL's motion validator and (``is_valid``) state validity checker for one grid.

        A motion is valid iff every cell its closed segment touches is free; a state is valid
        iff every cell it touches is free: one byte lookup for a point inside a cell, the
        compiled check for a point on a cell boundary or out of bounds. ``load`` swaps the grid,
        so one validator serves every query on grids of its shape.
        """

        def __init__(self, si: Any, height: int, width: int) -> None:
            super().__init__(si)
            self.height = height
            self.width = width
            self.load(np.zeros((height, width), dtype=np.bool_))

        def load(self, grid: np.ndarray) -> None:
            """Check against ``grid`` (C-contiguous bool, this validator's shape) from now on."""
            self.grid = grid
            self.blocked = grid.tobytes()  # row-major, one byte per cell, 1 = blocked
            self.state_checks = 0
            self.free_motions = 0
            self.blocked_motions = 0

        def checkMotion(self, s1: Any, s2: Any) -> bool:  # noqa: N802 (OMPL's name)
            if segment_is_free(self.grid, s1[0], s1[1], s2[0], s2[1]):
                self.free_motions += 1
                return True
            self.blocked_motions += 1
            return False

        def is_valid(self, state: Any) -> bool:
            self.state_checks += 1
            x = state[0]
            y = state[1]
            c = int(x)
            r = int(y)
            if lo < x - c < hi and lo < y - r < hi and c < self.width and r < self.height:
                return not self.blocked[r * self.width + c]
            return point_is_free(self.grid, x, y)

    return GridValidator


class _CellTable(dict):
    """Cell id (``row * width + col``) -> the ``(row, col)`` tuple, made on first use and then
    shared by every path on grids of this width (see ``_cell_table``)."""

    def __init__(self, width: int) -> None:
        super().__init__()
        self.width = width

    def __missing__(self, key: int) -> Cell:
        cell = self[key] = divmod(key, self.width)
        return cell


#: Grids of up to this many cells get a full list of cell tuples, larger ones a ``_CellTable``.
CELL_LIST_MAX = 128 * 128


def _cell_table(height: int, width: int) -> list[Cell] | _CellTable:
    """Cell id (``row * width + col``) -> the ``(row, col)`` tuple, shared by every path on
    grids of this shape: a path's cells are then no new objects (fewer allocations, and less
    for the garbage collector to walk while results are kept). A list on grids of up to
    ``CELL_LIST_MAX`` cells (the fastest lookup); a dict filled on demand on larger ones."""
    if height * width <= CELL_LIST_MAX:
        return [divmod(i, width) for i in range(height * width)]
    return _CellTable(width)


@dataclass
class _Scaffold:
    """The state space and space information for grids of one shape, reused across queries:
    nothing in them draws random numbers, so reuse does not change what a seed gives. ``cells``
    holds the shared cell tuples."""

    shape: tuple[int, int]
    space: Any
    si: Any
    validator: Any
    start: Any
    goal: Any
    cells: list[Cell] | _CellTable


def _scaffold(height: int, width: int) -> _Scaffold:
    from ompl import base as ob

    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, 0.0)
    bounds.setHigh(0, float(width))
    bounds.setLow(1, 0.0)
    bounds.setHigh(1, float(height))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    validator = _validator_class()(si, height, width)
    # The bound method and the validator hold no OMPL object: no reference cycle through C++.
    si.setStateValidityChecker(validator.is_valid)
    si.setMotionValidator(validator)
    si.setup()
    # The problem definition copies start and goal, so two states serve every query.
    start, goal = si.allocState(), si.allocState()
    cells = _cell_table(height, width)
    return _Scaffold((height, width), space, si, validator, start, goal, cells)


#: Planners whose scaffolds are dropped at exit, before nanobind looks for leaked objects.
_LIVE_PLANNERS: weakref.WeakSet[OMPLPlanner] = weakref.WeakSet()


@atexit.register
def _drop_scaffolds() -> None:
    for planner in list(_LIVE_PLANNERS):
        planner.release()


_X = operator.itemgetter(0)
_Y = operator.itemgetter(1)


def _vertices(path: Any) -> list[float]:
    """The x coordinates of an OMPL PathGeometric's vertices, then their y coordinates."""
    states = path.getStates()
    xy = list(map(_X, states))
    xy += map(_Y, states)
    return xy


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

    #: How many grid shapes keep a scaffold (state space and space information) at a time.
    MAX_SCAFFOLDS = 4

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
        if self.config.mode == "anytime" and name in NO_ANYTIME:
            raise GridbenchError(
                f"planner 'ompl:{name}' cannot run in anytime mode: {NO_ANYTIME[name]}"
            )
        self._class = getattr(og, name)
        self._log_level = _log_levels()[self.config.log_level]
        self._quiet = self.config.log_level == "none"
        setters = planner_parameters(self._class)
        for key in self.config.params:
            if key not in setters:
                raise _unknown_param(f"ompl:{name}", key, setters)
        self._setters = [(key, setters[key], value) for key, value in self.config.params.items()]
        #: The graph's roots, where ``samples`` is counted from the free motions (else 0).
        self._roots = 0
        if not self.config.params.get("intermediate_states", False):
            self._roots = GRAPH_FROM_MOTIONS.get(name, 0)
        self._scaffolds: dict[tuple[int, int], _Scaffold] = {}
        self._last_scaffold: _Scaffold | None = None  # the last query's, without a lookup
        _LIVE_PLANNERS.add(self)
        # Check the parameter values and read the planner's specs on a throwaway instance.
        with _LOCK:
            probe = self._probe()
        #: Whether OMPL says the planner optimises its solution (it then runs on in anytime mode).
        self.optimizing = bool(re.search(r"Can optimize solutions:\s*Yes", probe))
        # Compile (or load) the kernels and run OMPL once now, so that the first timed query
        # pays for neither.
        # (In first-solution mode: the warm-up is not a benchmark, and its straight-line optimum
        # is the case SORRTstar's anytime search cannot leave.)
        warm = np.zeros((2, 2), dtype=np.bool_)
        with _LOCK:
            self._solve(
                warm, (0, 0), (1, 1), Budget(time_s=1.0), 1, time.perf_counter(), {}, "first", "4"
            )

    def release(self) -> None:
        """Drop the cached OMPL objects (they are rebuilt when needed; a query that is running
        keeps its own)."""
        self._scaffolds.clear()
        self._last_scaffold = None

    def _probe(self) -> str:
        from ompl import base as ob
        from ompl import util as ou

        ou.setLogLevel(self._log_level)
        scaffold = _scaffold(1, 1)
        start = scaffold.si.allocState()
        start[0] = start[1] = 0.25
        goal = scaffold.si.allocState()
        goal[0] = goal[1] = 0.75
        pdef = ob.ProblemDefinition(scaffold.si)
        pdef.setStartAndGoalStates(start, goal)
        return self._build(scaffold.si, pdef).printProperties()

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

    def _scaffold_for(self, height: int, width: int) -> _Scaffold:
        key = (height, width)
        scaffolds = self._scaffolds
        scaffold = scaffolds.pop(key, None)
        if scaffold is None:
            scaffold = _scaffold(height, width)
            while len(scaffolds) >= self.MAX_SCAFFOLDS:
                scaffolds.pop(next(iter(scaffolds)))
        scaffolds[key] = scaffold  # most recently used last
        return scaffold

    def plan(self, problem: Problem, budget: Budget, rng: np.random.Generator) -> PlanResult:
        """A path from start to goal on the cells the OMPL solution traverses, or None; its
        steps are legal under ``problem.moves`` (see "Result conversion" above)."""
        t0 = time.perf_counter()
        grid = np.ascontiguousarray(problem.grid, dtype=np.bool_)
        height, width = grid.shape
        start, goal = problem.start, problem.goal
        if not (0 <= start[0] < height and 0 <= start[1] < width):
            raise ValueError(f"start {start} is outside the {height}x{width} grid")
        if not (0 <= goal[0] < height and 0 <= goal[1] < width):
            raise ValueError(f"goal {goal} is outside the {height}x{width} grid")
        seed = int(rng.integers(1, 2**31 - 1))
        info: dict[str, Any] = {"planner": self.name, "mode": self.config.mode, "seed": seed}
        if start == goal and not grid[start]:
            info.update(status="start is the goal", first_solution_s=0.0, length=0.0)
            return PlanResult(path=[start], info=info)
        with _LOCK:
            return self._solve(
                grid, start, goal, budget, seed, t0, info, self.config.mode, problem.moves
            )

    def _solve(
        self,
        grid: np.ndarray,
        start_cell: Cell,
        goal_cell: Cell,
        budget: Budget,
        seed: int,
        t0: float,
        info: dict[str, Any],
        mode: str,
        moves: str,
    ) -> PlanResult:
        ob, og, ou = _ompl_modules()
        # Seed first: every OMPL generator made from here on is determined by the seed. The
        # reseeding logs an error ("generation already started"), which is expected here.
        ou.setLogLevel(ou.LogLevel.LOG_NONE)
        ou.RNG.setSeed(seed)
        if not self._quiet:
            ou.setLogLevel(self._log_level)

        scaffold = self._last_scaffold
        if scaffold is None or scaffold.shape != grid.shape:
            scaffold = self._last_scaffold = self._scaffold_for(*grid.shape)
        si = scaffold.si
        validator = scaffold.validator
        validator.load(grid)
        start = scaffold.start
        goal = scaffold.goal
        start_x = start[0] = start_cell[1] + 0.5
        start_y = start[1] = start_cell[0] + 0.5
        goal_x = goal[0] = goal_cell[1] + 0.5
        goal_y = goal[1] = goal_cell[0] + 0.5
        pdef = ob.ProblemDefinition(si)
        pdef.setStartAndGoalStates(start, goal)
        objective = None
        if self.optimizing:
            objective = ob.PathLengthOptimizationObjective(si)
            # Any cost is good enough: an optimising planner stops at its first exact solution.
            objective.setCostThreshold(ob.Cost(math.inf))
            pdef.setOptimizationObjective(objective)
        planner = self._build(si, pdef)

        reserve = min(max(self.config.time_margin * budget.time_s, MIN_RESERVE_S), budget.time_s)
        solve_end = t0 + budget.time_s - reserve
        simplify_end = t0 + budget.time_s - reserve / 4.0
        stop = ob.plannerOrTerminationCondition(
            ob.timedPlannerTerminationCondition(max(solve_end - time.perf_counter(), 0.0)),
            ob.exactSolnPlannerTerminationCondition(pdef),
        )
        # solve_s (and simplify_s) time OMPL's call alone: what is around it is the adapter's.
        t_solve = time.perf_counter()
        status = planner.solve(stop)
        t_solved = time.perf_counter()
        info["setup_s"] = t_solve - t0
        first_path = None
        info["first_solution_s"] = None
        exact = pdef.hasExactSolution()
        if exact:
            info["first_solution_s"] = t_solved - t0
            if objective is not None and mode == "anytime":
                first_path = og.PathGeometric(pdef.getSolutionPath())
                if pdef.hasOptimizedSolution():
                    # It met the infinite threshold and would outrank every later solution.
                    pdef.clearSolutionPaths()
                objective.setCostThreshold(ob.Cost(0.0))
                remaining = solve_end - time.perf_counter()
                if remaining > 0:
                    stop = ob.timedPlannerTerminationCondition(remaining)
                    t_more = time.perf_counter()
                    status = planner.solve(stop)
                    t_solved += time.perf_counter() - t_more
                exact = pdef.hasExactSolution()
        info["solve_s"] = t_solved - t_solve
        info["status"] = status.asString()
        info["state_checks"] = validator.state_checks
        info["motion_checks"] = validator.free_motions + validator.blocked_motions
        if self._roots and exact:  # each free motion added one state to the tree
            samples = self._roots + validator.free_motions
        elif hasattr(planner, "milestoneCount"):  # a roadmap: PlannerData would copy every edge
            samples = int(planner.milestoneCount())
        elif self.name in NO_PLANNER_DATA:
            samples = validator.state_checks
        else:
            data = ob.PlannerData(si)
            planner.getPlannerData(data)
            samples = int(data.numVertices())
            del data

        path = pdef.getSolutionPath() if exact else None
        if first_path is not None and (path is None or first_path.length() < path.length()):
            path = first_path
        if path is None:
            info["length"] = None
            failure = f"OMPL: {info['status']}" if info.get("status") else "OMPL found no path"
            return PlanResult(path=None, samples=samples, info=info, failure=failure)
        info["length"] = path.length()
        simplify = self.config.simplify
        if simplify:  # only the simplified path's vertices are read, unless it is refused
            first = path.getState(0)
            last = path.getState(path.getStateCount() - 1)
            ends = first[0], first[1], last[0], last[1]
        else:
            xy = _vertices(path)
            n = len(xy) // 2
            ends = xy[0], xy[n], xy[n - 1], xy[-1]
        if (
            abs(ends[0] - start_x) > 1e-6
            or abs(ends[1] - start_y) > 1e-6
            or abs(ends[2] - goal_x) > 1e-6
            or abs(ends[3] - goal_y) > 1e-6
        ):  # an OMPL bug, not a solution (AORRTC in 2.0.1 returned such paths)
            info["status"] = f"OMPL's path runs from {ends[:2]} to {ends[2:]}, not start to goal"
            return PlanResult(path=None, samples=samples, info=info, failure=info["status"])
        info["simplified_length"] = None
        path_cell_ids = _kernels().path_cell_ids
        diagonals = DIAGONAL_CODES[moves]
        if simplify:
            ids = None
            t_simplify = time.perf_counter()
            remaining = simplify_end - t_simplify
            info["simplify_s"] = 0.0
            if remaining > 0:
                shorter = og.PathGeometric(path)
                og.PathSimplifier(si).simplify(shorter, remaining, False)
                info["simplify_s"] = time.perf_counter() - t_simplify
                # The validator is exact, so simplifying cannot break the path; checking it
                # costs microseconds and keeps the unsimplified path if it ever did.
                xy = _vertices(shorter)
                ids = path_cell_ids(grid, np.array(xy), True, diagonals)
                if len(ids):
                    info["simplified_length"] = shorter.length()
                else:
                    ids = None
            if ids is None:
                xy = _vertices(path)
                ids = path_cell_ids(grid, np.array(xy), False, diagonals)
        else:
            ids = path_cell_ids(grid, np.array(xy), False, diagonals)
        if self.config.record_polyline:
            n = len(xy) // 2
            info["polyline"] = [[x, y] for x, y in zip(xy[:n], xy[n:], strict=True)]
        cells = scaffold.cells
        path_cells = [cells[i] for i in ids.tolist()]  # shared (row, col) tuples
        return PlanResult(path=path_cells, samples=samples, info=info)


def make(name: str, **config: Any) -> OMPLPlanner:
    """The OMPL planner ``name`` (``RRTConnect``, ...) with ``config`` (see OMPLConfig)."""
    return OMPLPlanner(name, _parse_config(name, config))


class _Family:
    """The ``ompl:*`` registry family: every supported geometric planner of the installed OMPL."""

    def names(self) -> list[str]:
        return names()

    def make(self, name: str, suite: Any = None, **config: Any) -> OMPLPlanner:
        # ``suite`` (the suite being run, which the registry may pass on) does not matter here.
        return make(name, **config)


#: The registry's family entry point (``ompl:* = planners.ompl:family``).
family = _Family()
