"""The contract is the only door: built-in planners import from gridbench only what a third-party
planner may (DESIGN.md, "Layout"), and gymnasium is imported at module level only by the two
gymnasium wrappers (``gridbench/rl/env.py``, ``gridbench/rl/vector_env.py``).

The imports are read from the source (every ``import`` and ``from ... import`` statement, at
any depth, including those inside functions), so a side door opened lazily is found too; a
subprocess then imports every built-in planner module and the framework with gymnasium blocked.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: What a built-in planner may import from gridbench (modules, and ``from gridbench import X``).
ALLOWED = {
    "gridbench.api",
    "gridbench.moves",
    "gridbench.oracle",
    "gridbench.metrics",
    "gridbench.errors",
    "gridbench.training",
    "gridbench.rl.mdp",
    "gridbench.rl.observations",
}

#: The only modules that may import gymnasium at module level.
GYM_WRAPPERS = {"gridbench/rl/env.py", "gridbench/rl/vector_env.py"}


def _sources(folder: str) -> list[Path]:
    return sorted(p for p in (ROOT / folder).rglob("*.py") if "__pycache__" not in p.parts)


def _imports(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, module) of every import in ``tree``; ``from a import b`` gives ``a.b`` as well as
    ``a`` (``b`` may be a module)."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names]
    return found


def _gridbench_target(name: str) -> str | None:
    """The gridbench module ``name`` (``gridbench.x.y`` or ``gridbench.x.y.attr``) reaches, as the
    longest prefix that is one of gridbench's modules; None for a name outside gridbench."""
    if name != "gridbench" and not name.startswith("gridbench."):
        return None
    parts = name.split(".")
    for end in range(len(parts), 0, -1):
        candidate = parts[:end]
        path = ROOT.joinpath(*candidate)
        if path.with_suffix(".py").is_file() or (path / "__init__.py").is_file():
            return ".".join(candidate)
    return name


def test_built_in_planners_import_only_the_contract():
    offenders = []
    for path in _sources("planners"):
        for line, name in _imports(ast.parse(path.read_text(), str(path))):
            target = _gridbench_target(name)
            if target is not None and target not in ALLOWED:
                offenders.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    assert not offenders, "\n".join(offenders)


def test_the_import_reader_sees_lazy_and_from_imports():
    """The check above would catch each kind of side door (a guard against a reader that
    silently finds nothing)."""
    source = (
        "import gridbench.suite\n"
        "from gridbench import runner\n"
        "from gridbench.api import Problem\n"
        "def f():\n"
        "    from gridbench.scenarios.planning import draw_start\n"
    )
    targets = {_gridbench_target(n) for _, n in _imports(ast.parse(source))}
    assert {"gridbench.suite", "gridbench.runner", "gridbench.scenarios.planning"} <= targets
    assert "gridbench.api" in targets


def _module_level_imports(tree: ast.Module) -> list[tuple[int, str]]:
    """Imports run when the module is imported: top-level statements and those nested in
    top-level ``if``/``try``/``with`` blocks (not inside functions or classes)."""
    found: list[tuple[int, str]] = []

    def visit(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.Import):
                found.extend((node.lineno, a.name) for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module:
                found.append((node.lineno, node.module))
            elif isinstance(node, ast.If | ast.With):
                visit(node.body)
                visit(getattr(node, "orelse", []))
            elif isinstance(node, ast.Try):
                visit(node.body)
                for handler in node.handlers:
                    visit(handler.body)
                visit(node.orelse)
                visit(node.finalbody)

    visit(tree.body)
    return found


def test_only_the_gym_wrappers_import_gymnasium_at_module_level():
    offenders = []
    for folder in ("gridbench", "planners"):
        for path in _sources(folder):
            rel = str(path.relative_to(ROOT))
            if rel in GYM_WRAPPERS:
                continue
            for line, name in _module_level_imports(ast.parse(path.read_text(), rel)):
                if name == "gymnasium" or name.startswith("gymnasium."):
                    offenders.append(f"{rel}:{line} imports {name}")
    assert not offenders, "\n".join(offenders)
    for wrapper in GYM_WRAPPERS:
        assert (ROOT / wrapper).is_file(), wrapper


def _planner_modules() -> list[str]:
    return [
        ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        for p in _sources("planners")
    ]


@pytest.mark.slow
def test_everything_but_the_wrappers_imports_without_gymnasium():
    """Every built-in planner module that needs no torch or OMPL, the framework's modules and
    the RL layer's numpy part import with gymnasium blocked (as on ``pip install .``)."""
    modules = [
        m
        for m in _planner_modules()
        if not m.startswith(
            ("planners.dqn", "planners.neural_astar", "planners.ompl", "planners.sb3")
        )
    ]
    modules += [
        "gridbench",
        "gridbench.cli",
        "gridbench.runner",
        "gridbench.registry",
        "gridbench.training",
        "gridbench.rl.mdp",
        "gridbench.rl.observations",
    ]
    code = (
        "import importlib, sys\n"
        "sys.modules['gymnasium'] = None\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "assert 'gymnasium' not in [m for m in sys.modules if sys.modules[m] is not None]\n"
        "print('ok')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]
