"""Progress for ``make bench``: one line per finished benchmark (its name, median and group), as
it finishes, also under ``-q``, where pytest-benchmark prints nothing until its tables at the end.

A plugin, not a ``conftest.py`` (a second module named ``conftest`` would shadow the one in
``tests/`` that the benchmarks import from): ``make bench`` loads it with
``-p tests.benchmarks.bench_progress``; so can any ``python -m pytest`` run from the checkout.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

import pytest


def _duration(seconds: float) -> str:
    """``seconds`` in the unit that keeps 1 to 3 digits before the point."""
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds / 1e-9:.3g} ns"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Generator[None]:
    outcome: Any = yield
    if call.when != "call" or not outcome.get_result().passed:
        return
    fixture = getattr(item, "funcargs", {}).get("benchmark")
    metadata = getattr(fixture, "stats", None)
    if metadata is None:  # skipped (--benchmark-skip) or disabled
        return
    reporter = item.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is None:
        return
    stats = metadata.stats
    reporter.write_line(
        f"done {item.name}: median {_duration(stats.median)} over {stats.rounds} rounds"
        f" [{fixture.group}]"
    )
