"""index.html in a real browser: headless Chromium (Debian's ``chromium``) opens it from disk and
is driven over the DevTools protocol (``websocket-client``, a dev dependency).

Skipped when Chromium is not installed, unless ``GRIDBENCH_REQUIRE_BROWSER=1`` (set by .ci/run),
in which case a missing browser fails the test.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from test_leaderboard import XSS, Spec, write_synthetic_db

from gridbench import leaderboard

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
REQUIRED = os.environ.get("GRIDBENCH_REQUIRE_BROWSER") == "1"


def _unavailable(reason: str, required: bool = REQUIRED) -> None:
    if required:
        pytest.fail(f"{reason}, and GRIDBENCH_REQUIRE_BROWSER=1")
    pytest.skip(reason)


def _chromium(
    required: bool = REQUIRED, candidates: tuple[str, ...] = ("chromium", "/usr/bin/chromium")
) -> str:
    for name in candidates:
        path = shutil.which(name)
        if path is not None:
            return path
    _unavailable("no chromium installed (apt-get install chromium)", required)
    raise AssertionError("unreachable")


class DevTools:
    """Just enough of the Chrome DevTools protocol: commands, and the events seen meanwhile."""

    def __init__(self, url: str) -> None:
        import websocket

        # Chromium refuses websocket clients that send an Origin it was not told to allow.
        self.ws = websocket.create_connection(url, timeout=30, suppress_origin=True)
        self.last_id = 0
        self.events: list[dict[str, Any]] = []

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self.last_id += 1
        self.ws.send(json.dumps({"id": self.last_id, "method": method, "params": params}))
        while True:
            message = json.loads(self.ws.recv())
            if message.get("id") == self.last_id:
                if "error" in message:
                    raise AssertionError(f"{method}: {message['error']}")
                return message.get("result", {})
            self.events.append(message)

    def wait_for(self, event: str, timeout_s: float = 30.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while True:
            for message in self.events:
                if message.get("method") == event:
                    return message
            if time.monotonic() > deadline:
                raise AssertionError(f"no {event} within {timeout_s} s")
            self.events.append(json.loads(self.ws.recv()))

    def evaluate(self, expression: str) -> Any:
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in result:
            raise AssertionError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def click(self, selector: str) -> None:
        """A real mouse click (press and release) at the middle of the element."""
        box = self.evaluate(
            f"(() => {{ const e = document.querySelector({json.dumps(selector)});"
            " e.scrollIntoView({block: 'center'}); const r = e.getBoundingClientRect();"
            " return [r.left + r.width / 2, r.top + r.height / 2]; })()"
        )
        for kind in ("mousePressed", "mouseReleased"):
            self.call(
                "Input.dispatchMouseEvent",
                type=kind,
                x=box[0],
                y=box[1],
                button="left",
                clickCount=1,
            )

    def close(self) -> None:
        self.ws.close()


@pytest.fixture
def browser(tmp_path: Path) -> Iterator[DevTools]:
    chromium = _chromium()
    try:
        import websocket  # noqa: F401
    except ImportError:
        _unavailable("websocket-client is not installed (pip install -e '.[dev]')")
    profile = tmp_path / "chromium-profile"
    proc = subprocess.Popen(
        [
            chromium,
            *FLAGS,
            f"--user-data-dir={profile}",
            "--remote-debugging-port=0",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    client = None
    try:
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 60
        while not (port_file.is_file() and port_file.read_text().strip()):
            assert proc.poll() is None, f"chromium exited with {proc.returncode}"
            assert time.monotonic() < deadline, "chromium did not open its DevTools port"
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        no_proxy = urllib.request.build_opener(urllib.request.ProxyHandler({}))
        with no_proxy.open(f"http://127.0.0.1:{port}/json/list", timeout=30) as response:
            targets = json.load(response)
        page = next(t for t in targets if t["type"] == "page")
        client = DevTools(page["webSocketDebuggerUrl"])
        yield client
    finally:
        if client is not None:
            client.close()
        _stop(proc)


def _stop(proc: subprocess.Popen) -> None:
    """End the browser and its helper processes (the process group it was started in)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
            proc.wait(timeout=10)
            return
        except ProcessLookupError:
            return
        except subprocess.TimeoutExpired:
            continue


PLANNERS = {
    # Success rates far apart: the ranking follows them. Times in another order. Between them
    # every column a ranking can have: samples, rollout steps, training, training per query.
    "astar": Spec(success=1.00, time_ms=5.0),
    "bfs": Spec(success=0.90, time_ms=0.5),
    XSS: Spec(success=0.80, time_ms=2.0),
    "ompl:InformedRRTstar": Spec(success=0.65, time_ms=20.0, expansions=0, samples=1500),
    "qlearning": Spec(
        success=0.50, time_ms=3.0, steps=20, info={"train_steps": 32187, "train_time_s": 0.02}
    ),
    "dqn": Spec(
        success=0.35,
        time_ms=1.5,
        expansions=0,
        steps=4,
        failure="too-long",
        reason="over the step limit",
        train_steps=300_000,
        train_time_s=300.0,
    ),  # fmt: skip
    "random-walk": Spec(success=0.15, time_ms=1.0),
}
#: A second suite: a learner trained for it (and not for the first), and two of the planners.
OTHER = {"astar": Spec(success=1.0), "bfs": Spec(success=0.9), "pn-dqn": Spec(success=0.8)}
ROWS = "#ranking-0 tbody tr"
WIDTH = 1400


def _column(devtools: DevTools, index: int) -> list[str]:
    return devtools.evaluate(
        f"Array.from(document.querySelectorAll({json.dumps(ROWS)}))"
        f".map(r => r.cells[{index}].textContent)"
    )


def _cells(devtools: DevTools, selector: str) -> list[list[str]]:
    return devtools.evaluate(
        f"Array.from(document.querySelectorAll({json.dumps(selector)}))"
        ".map(r => Array.from(r.cells).map(c => c.textContent))"
    )


def test_index_html_in_chromium(tmp_path: Path, browser: DevTools):
    db = write_synthetic_db(tmp_path / "r.sqlite", PLANNERS, scenarios=300)
    # A learner without weights for the suite: listed apart, with its command.
    write_synthetic_db(db, {"pn-dqn": Spec(untrained=f"gridbench train {XSS}")}, scenarios=300)
    write_synthetic_db(db, OTHER, scenarios=100, suite="warehouse", suite_hash="77aa")
    board = leaderboard.generate(db, tmp_path / "board", n_boot=500)
    assert [s.suite for s in board.sections] == ["synthetic", "warehouse"]
    entries = board.sections[0].entries
    assert [e.planner for e in entries] == list(PLANNERS)

    browser.call("Page.enable")
    browser.call("Runtime.enable")
    browser.call("Log.enable")  # CSP violations and failed loads are reported here
    # A 1 400-pixel window, as the issue read the page in.
    browser.call(
        "Emulation.setDeviceMetricsOverride",
        width=WIDTH,
        height=900,
        deviceScaleFactor=1,
        mobile=False,
    )
    browser.call("Page.navigate", url=(tmp_path / "board" / "index.html").as_uri())
    browser.wait_for("Page.loadEventFired")
    assert browser.evaluate("document.documentElement.clientWidth") <= WIDTH

    # The overview comes first: one row per planner, one column per suite.
    first_table = browser.evaluate("document.querySelector('table').id")
    assert first_table == "overview"
    headers = browser.evaluate(
        "Array.from(document.querySelectorAll('#overview thead th')).map(h => h.textContent)"
    )
    assert headers == ["planner", "synthetic", "warehouse"]
    overview = {row[0]: row[1:] for row in _cells(browser, "#overview tbody tr")}
    assert len(_cells(browser, "#overview tbody tr")) == len(overview)
    assert set(overview) == set(PLANNERS) | {"pn-dqn"}
    assert overview["pn-dqn"][0] == "—"  # not trained for synthetic, ranked on warehouse
    assert overview["pn-dqn"][1].endswith(" ms") and overview["random-walk"][1] == ""
    assert overview["astar"][0].startswith("1.00 · ")
    best = browser.evaluate(
        "Array.from(document.querySelectorAll('#overview td.best'))"
        ".map(c => [c.parentElement.cells[0].textContent, c.cellIndex])"
    )
    assert sorted(map(tuple, best)) == [("astar", 1), ("astar", 2)]

    # Each suite opens with its headline; methods and intervals are folded away.
    assert browser.evaluate("document.querySelector('#s0 p.headline').textContent").startswith(
        "Best on success (1.00): astar · fastest of them: astar, "
    )
    for folded in ("#intervals-0", "details p.note"):
        hidden = (
            "(e => !!e.closest('details:not([open])') && !e.checkVisibility())"
            f"(document.querySelector({json.dumps(folded)}))"
        )
        assert browser.evaluate(hidden), folded

    # No column of any ranking (nor of the overview) is off screen: the failures column last.
    tables = "#overview, table.ranking"
    off_screen = browser.evaluate(
        f"Array.from(document.querySelectorAll({json.dumps(tables)})).flatMap(t =>"
        " Array.from(t.tHead.rows[0].cells)"
        "  .filter(h => h.getBoundingClientRect().right > document.documentElement.clientWidth)"
        "  .map(h => t.id + ': ' + h.textContent))"
    )
    assert off_screen == []
    scrolled = browser.evaluate(
        "Array.from(document.querySelectorAll('div.scroll'))"
        ".filter(d => d.querySelector('#overview, table.ranking'))"
        ".filter(d => d.scrollWidth > d.clientWidth).length"
    )
    assert scrolled == 0

    # One row per planner, in rank order.
    assert browser.evaluate(f"document.querySelectorAll({json.dumps(ROWS)}).length") == len(
        PLANNERS
    )
    headers = browser.evaluate(
        "Array.from(document.querySelectorAll('#ranking-0 thead th')).map(h => h.textContent)"
    )
    assert headers[-1] == "failures"
    for column in ("samples", "rollout steps", "training", "training steps / query"):
        assert column in headers
    planner_col = headers.index("planner")
    assert _column(browser, planner_col) == list(PLANNERS)

    # A click on a header sorts by it (ascending), a second click reverses.
    time_col = headers.index("time median ms")
    header = f"#ranking-0 thead th:nth-child({time_col + 1})"
    by_time = [e.planner for e in sorted(entries, key=lambda e: e.time_median.value)]
    assert by_time != list(PLANNERS)
    browser.click(header)
    assert _column(browser, planner_col) == by_time
    assert browser.evaluate(f"document.querySelector({json.dumps(header)}).ariaSort") == (
        "ascending"
    )
    browser.click(header)
    assert _column(browser, planner_col) == by_time[::-1]
    browser.click(f"#ranking-0 thead th:nth-child({planner_col + 1})")
    assert _column(browser, planner_col) == sorted(PLANNERS, key=str.lower)

    untrained = _cells(browser, "#untrained-0 tbody tr")
    assert untrained == [["pn-dqn", "{}", "300", f"gridbench train {XSS}"]]

    # The planner named <script>alert(1)</script> is text in its cell, not a script.
    assert XSS in _column(browser, planner_col)
    assert browser.evaluate("document.scripts.length") == 1
    assert browser.evaluate("document.querySelectorAll('img').length") >= 3  # overview too
    dialogs = [e for e in browser.events if e.get("method") == "Page.javascriptDialogOpening"]
    assert dialogs == []
    errors = [e for e in browser.events if e.get("method") == "Runtime.exceptionThrown"]
    assert errors == []
    logged = [
        e["params"]["entry"]
        for e in browser.events
        if e.get("method") == "Log.entryAdded" and e["params"]["entry"]["level"] == "error"
    ]
    assert logged == []


def test_a_missing_browser_fails_when_required():
    missing = ("no-such-browser-here",)
    with pytest.raises(pytest.fail.Exception, match="GRIDBENCH_REQUIRE_BROWSER=1"):
        _chromium(required=True, candidates=missing)
    with pytest.raises(pytest.skip.Exception):
        _chromium(required=False, candidates=missing)
