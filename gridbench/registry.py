"""Planner plugins, found through the ``gridbench.planners`` entry-point group.

An entry point is a string ``module:attr`` naming a callable ``(**config) -> Planner``; built-in
planners are registered exactly like third-party ones (see ``pyproject.toml``). Discovery reads
package metadata only: listing names and descriptions imports no plugin code (descriptions are
read from the plugin's source with ``ast``). A plugin is imported when it is made or checked, and
one that fails to import is reported as unavailable with its error while the others still work.

A *family* entry point has a name ending in ``:*`` (``ompl:*``) and resolves to an object with
``names() -> list[str]`` (the member names without the prefix) and ``make(name, **config)``;
its members appear as ``ompl:<Name>``. Members are known only once the family is loaded.
"""

from __future__ import annotations

import ast
import difflib
import importlib.util
import inspect
import warnings
from dataclasses import dataclass
from functools import cache
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from gridbench.api import Planner
from gridbench.errors import GridbenchError

GROUP = "gridbench.planners"
FAMILY_SUFFIX = ":*"


@dataclass(frozen=True)
class PlannerInfo:
    """One line of ``gridbench planners``."""

    name: str
    description: str
    available: bool
    error: str = ""
    distribution: str = ""


@cache
def _entry_points() -> dict[str, EntryPoint]:
    found: dict[str, EntryPoint] = {}
    for ep in entry_points(group=GROUP):
        if ep.name in found and found[ep.name].value != ep.value:
            warnings.warn(
                f"planner name {ep.name!r} is claimed by both {found[ep.name].value} and "
                f"{ep.value}; using the first",
                RuntimeWarning,
                stacklevel=2,
            )
            continue
        found[ep.name] = ep
    return found


def _families() -> dict[str, EntryPoint]:
    return {
        name[: -len(FAMILY_SUFFIX)]: ep
        for name, ep in _entry_points().items()
        if name.endswith(FAMILY_SUFFIX)
    }


@cache
def _load(name: str) -> Any:
    """Import one entry point; raises GridbenchError saying why it is unavailable."""
    ep = _entry_points()[name]
    try:
        return ep.load()
    except Exception as exc:  # any import failure makes the plugin unavailable, not fatal
        raise GridbenchError(
            f"planner {name!r} is unavailable: {type(exc).__name__}: {exc}".splitlines()[0]
        ) from exc


def _family_members(prefix: str) -> list[str]:
    family = _load(prefix + FAMILY_SUFFIX)
    return [f"{prefix}:{member}" for member in family.names()]


def names(expand_families: bool = True) -> list[str]:
    """Registered planner names, sorted. Families are expanded into their members if they load;
    a family that cannot load is listed as ``prefix:*``."""
    result = [n for n in _entry_points() if not n.endswith(FAMILY_SUFFIX)]
    for prefix in _families():
        if not expand_families:
            result.append(prefix + FAMILY_SUFFIX)
            continue
        try:
            result.extend(_family_members(prefix))
        except GridbenchError:
            result.append(prefix + FAMILY_SUFFIX)
    return sorted(result)


def _unknown(name: str) -> GridbenchError:
    known = names()
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return GridbenchError(f"unknown planner {name!r}{hint} (known: {', '.join(known)})")


def _accepts_suite(factory: Any) -> bool:
    try:
        return "suite" in inspect.signature(factory).parameters
    except (TypeError, ValueError):
        return False


def make(name: str, suite: dict[str, Any] | None = None, **config: Any) -> Planner:
    """Build the planner registered as ``name`` with ``config``.

    ``suite`` describes the suite being run (``Suite.distribution()``); it is passed on only to
    factories that take a ``suite`` parameter (learners use it to find the checkpoint trained on
    that distribution), so ``suite`` is a reserved configuration key.
    """
    if name in _entry_points() and not name.endswith(FAMILY_SUFFIX):
        factory = _load(name)
        if suite is not None and _accepts_suite(factory):
            config = {**config, "suite": suite}
        return factory(**config)
    prefix, sep, member = name.partition(":")
    if sep and prefix in _families():
        family = _load(prefix + FAMILY_SUFFIX)
        if member not in family.names():
            raise _unknown(name)
        return family.make(member, **config)
    raise _unknown(name)


def check(name: str) -> PlannerInfo:
    """Import the plugin behind ``name`` and say whether it is usable."""
    description = describe(name)
    dist = _distribution(name)
    ep = _entry_point_for(name)
    try:
        if ep is None:
            raise _unknown(name)
        _load(ep.name)
    except GridbenchError as exc:
        return PlannerInfo(name, description, False, str(exc), dist)
    return PlannerInfo(name, description, True, "", dist)


def _entry_point_for(name: str) -> EntryPoint | None:
    eps = _entry_points()
    if name in eps:
        return eps[name]
    prefix = name.partition(":")[0]
    return eps.get(prefix + FAMILY_SUFFIX)


def _distribution(name: str) -> str:
    ep = _entry_point_for(name)
    dist = getattr(ep, "dist", None) if ep is not None else None
    return getattr(dist, "name", "") or ""


def describe(name: str) -> str:
    """First line of the docstring of the factory behind ``name`` (or of its module), read from
    source without importing the plugin."""
    ep = _entry_point_for(name)
    if ep is None:
        return ""
    return _source_docstring(ep.module, ep.attr or "")


@cache
def _source_docstring(module: str, attr: str) -> str:
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return ""
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        return ""
    try:
        with open(spec.origin, encoding="utf-8") as fh:
            tree = ast.parse(fh.read())
    except (OSError, SyntaxError):
        return ""
    doc = None
    top = attr.split(".")[0]
    for node in tree.body:
        if (
            isinstance(node, ast.FunctionDef | ast.ClassDef | ast.AsyncFunctionDef)
            and node.name == top
        ):
            doc = ast.get_docstring(node)
            break
    doc = doc or ast.get_docstring(tree) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def resolve(spec: str) -> list[str]:
    """Turn a ``--planners`` value (``all`` or comma-separated names) into planner names.

    ``all`` means every registered planner, including unavailable ones (they are recorded as
    unavailable by the runner, not silently skipped)."""
    spec = spec.strip()
    if not spec:
        raise GridbenchError("--planners: empty list of planners")
    if spec == "all":
        return names()
    requested = [part.strip() for part in spec.split(",") if part.strip()]
    out: list[str] = []
    for name in requested:
        if name.endswith(FAMILY_SUFFIX) and name[: -len(FAMILY_SUFFIX)] in _families():
            try:
                out.extend(_family_members(name[: -len(FAMILY_SUFFIX)]))
            except GridbenchError:
                out.append(name)
            continue
        if name not in _entry_points():
            prefix = name.partition(":")[0]
            if prefix not in _families() or name not in names():
                raise _unknown(name)
        out.append(name)
    return list(dict.fromkeys(out))


def refresh() -> None:
    """Forget discovered entry points and loaded plugins (after installing a plugin)."""
    _entry_points.cache_clear()
    _load.cache_clear()
    _source_docstring.cache_clear()
