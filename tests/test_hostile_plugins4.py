"""Plugin code run in the driver beyond imports (hostile inputs, round three): factories and a
family's ``names()``, ``describe()`` and ``make()`` that sleep or print terminal escapes, families
that list bad members, and names with invisible variation selectors. Each is bounded by
``$GRIDBENCH_IMPORT_TIMEOUT_S``, shown escaped, or refused with its reason, and the planner beside
it still runs; all through the CLI with a plugin written here."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from conftest import ORACLE_WALK, clean, cli_env, run_cli, write_plugin
from test_hostile_plugins import _stored

PLUGIN = (
    ORACLE_WALK
    + """
import os
import time

from gridbench.api import PlanResult

ESC = '\\x1b[2J\\x1b]0;pwned\\x07'


class Walker:
    '''Walks down the oracle's distances.'''

    def plan(self, problem, budget, rng):
        return PlanResult(path=oracle_walk(problem))


def ok():
    '''Plain walker.'''
    return Walker()


def sleeps():
    '''Sleeping factory.'''
    time.sleep(600)


def prints():
    '''Printing factory.'''
    print(ESC + 'factory says hi')
    os.write(2, b'\\x1b[31mraw fd 2\\n')
    return Walker()


class Family:
    '''A family.'''

    def __init__(self, how='', members=('one', 'two')):
        self.how, self.members = how, list(members)

    def names(self):
        if self.how == 'names-sleeps':
            time.sleep(600)
        if self.how == 'names-raises':
            raise ValueError('boom')
        if self.how == 'names-prints':
            print(ESC + 'names says hi')
        return self.members

    def describe(self, member):
        if self.how == 'describe-sleeps':
            time.sleep(600)
        return 'member ' + member

    def make(self, name, **config):
        if self.how == 'make-sleeps':
            time.sleep(600)
        return Walker()


names_sleeps = Family('names-sleeps')
names_raises = Family('names-raises')
names_prints = Family('names-prints')
describe_sleeps = Family('describe-sleeps')
make_sleeps = Family('make-sleeps')
bad_members = Family(members=['good', 'twice', 'twice', '', '*', 3])
"""
)

ENTRY_POINTS = {
    "h4-ok": "h4plug:ok",
    "h4-sleeps": "h4plug:sleeps",
    "h4-prints": "h4plug:prints",
}

FAMILIES = {
    "names-sleeps": "names_sleeps",
    "names-raises": "names_raises",
    "names-prints": "names_prints",
    "describe-sleeps": "describe_sleeps",
    "make-sleeps": "make_sleeps",
    "bad-members": "bad_members",
}


def _site(tmp_path: Path, entry_points: dict[str, str]) -> Path:
    return write_plugin(tmp_path / "site", "h4plug", entry_points, PLUGIN)


def _env(site: Path, timeout_s: str = "1") -> dict[str, str]:
    return {**cli_env(site), "GRIDBENCH_IMPORT_TIMEOUT_S": timeout_s}


def _family(tmp_path: Path, kind: str) -> dict[str, str]:
    """The environment with family ``fam:*`` of ``kind`` and planner ``h4-ok`` installed."""
    eps = {"fam:*": f"h4plug:{FAMILIES[kind]}", "h4-ok": "h4plug:ok"}
    return _env(_site(tmp_path, eps))


@pytest.fixture
def suite(tiny_suite: Path) -> Path:
    return tiny_suite


def _listing(proc: subprocess.CompletedProcess) -> dict[str, str]:
    """``gridbench planners``' lines of the plugin's planners by name."""
    clean(proc)
    lines = [line for line in proc.stdout.splitlines() if line.startswith(("fam:", "h4-"))]
    return {line.split()[0]: line for line in lines}


def _run(suite: Path, planners: str, env: dict[str, str], db: Path) -> subprocess.CompletedProcess:
    return run_cli(
        "run", str(suite), "--planners", planners, "--db", str(db), "--no-progress",
        env=env, timeout=30,
    )  # fmt: skip


# --- factories -------------------------------------------------------------------------------


def test_a_sleeping_factory_is_stopped_and_its_queries_fail_with_the_reason(tmp_path, suite):
    env = _env(_site(tmp_path, ENTRY_POINTS))
    db = tmp_path / "s.sqlite"
    proc = _run(suite, "h4-sleeps,h4-ok", env, db)
    clean(proc)
    stored = _stored(db)
    assert [s for s, _ in stored["h4-ok"]] == ["ok"] * 3
    assert len(stored["h4-sleeps"]) == 3
    for status, reason in stored["h4-sleeps"]:
        assert status == "error"
        assert "its factory took more than 1 s ($GRIDBENCH_IMPORT_TIMEOUT_S)" in reason, reason


def test_what_a_factory_prints_is_one_escaped_note(tmp_path, suite):
    env = _env(_site(tmp_path, ENTRY_POINTS), "60")
    db = tmp_path / "p.sqlite"
    proc = _run(suite, "h4-prints", env, db)
    clean(proc)
    notes = [line for line in proc.stderr.splitlines() if "factory says hi" in line]
    assert notes, proc.stderr
    for note in notes:  # the driver's build, and each worker's
        assert note.startswith("gridbench: note: planner 'h4-prints' printed while its factory")
        assert "\\x1b[2J" in note and "raw fd 2" in note
    assert [s for s, _ in _stored(db)["h4-prints"]] == ["ok"] * 3


# --- families --------------------------------------------------------------------------------


def test_a_family_whose_names_sleeps_is_listed_unavailable(tmp_path):
    lines = _listing(run_cli("planners", env=_family(tmp_path, "names-sleeps"), timeout=30))
    assert "unavailable: the family's names() took more than 1 s" in lines["fam:*"], lines


def test_a_member_of_a_family_whose_names_sleeps_is_left_out_of_the_run(tmp_path, suite):
    env = _family(tmp_path, "names-sleeps")
    db = tmp_path / "n.sqlite"
    proc = _run(suite, "fam:one,h4-ok", env, db)
    clean(proc)
    assert "fam:one" in proc.stderr and "names() took more than 1 s" in proc.stderr
    assert set(_stored(db)) == {"h4-ok"}


def test_a_family_whose_names_raises_is_listed_unavailable_with_the_reason(tmp_path):
    lines = _listing(run_cli("planners", env=_family(tmp_path, "names-raises"), timeout=30))
    assert "unavailable: the family's names() raised ValueError: boom" in lines["fam:*"], lines
    assert lines["h4-ok"].split()[1] == "available"


def test_what_a_familys_names_prints_is_one_escaped_note(tmp_path):
    proc = run_cli("planners", env=_family(tmp_path, "names-prints"), timeout=30)
    lines = _listing(proc)
    assert lines["fam:one"].split()[1] == "available"
    notes = [line for line in proc.stderr.splitlines() if "names says hi" in line]
    assert len(notes) == 1, proc.stderr
    assert notes[0].startswith("gridbench: note: planner family 'fam' printed while the family")
    assert "\\x1b[2J" in notes[0]


def test_a_family_whose_describe_sleeps_makes_its_members_unavailable(tmp_path):
    lines = _listing(run_cli("planners", env=_family(tmp_path, "describe-sleeps"), timeout=30))
    for member in ("fam:one", "fam:two"):
        assert "unavailable: the family's describe() took more than 1 s" in lines[member], lines
    assert lines["h4-ok"].split()[1] == "available"


def test_a_family_whose_make_sleeps_fails_its_queries_and_the_run_goes_on(tmp_path, suite):
    env = _family(tmp_path, "make-sleeps")
    db = tmp_path / "m.sqlite"
    proc = _run(suite, "fam:one,h4-ok", env, db)
    clean(proc)
    stored = _stored(db)
    assert [s for s, _ in stored["h4-ok"]] == ["ok"] * 3
    assert [s for s, _ in stored["fam:one"]] == ["error"] * 3
    assert all("its make() took more than 1 s" in r for _, r in stored["fam:one"]), stored


def test_bad_family_members_are_refused_with_the_reason(tmp_path):
    proc = run_cli("planners", env=_family(tmp_path, "bad-members"), timeout=30)
    lines = _listing(proc)
    assert lines["fam:good"].split()[1] == "available"
    assert proc.stdout.count("fam:twice ") == 1
    assert "unavailable: the family's names() lists this name more than once" in lines["fam:twice"]
    assert "unavailable: member name is empty" in lines["fam:''"]
    assert "unavailable: member name '*' is fam:*'s" in lines["fam:'*'"]
    not_str = "unavailable: the family's names() gave a member that is not a str (int)"
    assert not_str in lines["fam:<int>"]
    assert "member twice" not in lines["fam:twice"]  # a refused member's describe() not asked
    assert "fam:*" not in lines


# --- names -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "char", ["\ufe0f", "\ufe00", "\U000e0100", "\u180b", "\u2800", "\u3164", "\uffa0"]
)
def test_a_name_with_a_character_that_shows_as_nothing_is_refused(tmp_path, char):
    site = _site(tmp_path, {f"h4-ok{char}": "h4plug:ok"})
    proc = run_cli("planners", env=_env(site), timeout=30)
    clean(proc)
    (line,) = [x for x in proc.stdout.splitlines() if x.startswith("h4-ok")]
    assert char not in line
    assert line.startswith("h4-ok\\u") or line.startswith("h4-ok\\U"), line
    assert "unavailable: name holds invisible characters" in line, line


def test_a_third_party_planner_cannot_take_a_builtin_name(tmp_path):
    env = _env(_site(tmp_path, {"astar": "h4plug:ok", "h4-ok": "h4plug:ok"}))
    proc = run_cli("planners", env=env, timeout=30)
    clean(proc)
    assert "Warning" not in proc.stderr, proc.stderr
    lines = {line.split()[0]: line for line in proc.stdout.splitlines() if line.strip()}
    assert lines["astar"].split()[1] == "available" and "Plain walker" not in lines["astar"]
    taken = "name already taken by gridbench's own planner (distribution gridbench)"
    assert f"unavailable: {taken}" in lines["astar@h4plug"], lines["astar@h4plug"]


def test_a_third_party_planner_under_a_builtin_name_is_left_out_of_the_run(tmp_path, suite):
    env = _env(_site(tmp_path, {"astar": "h4plug:ok", "h4-ok": "h4plug:ok"}))
    taken = "name already taken by gridbench's own planner (distribution gridbench)"
    db = tmp_path / "t.sqlite"
    ran = _run(suite, "astar@h4plug,h4-ok", env, db)
    clean(ran)
    assert "skipping planner 'astar@h4plug'" in ran.stderr and taken in ran.stderr
    assert set(_stored(db)) == {"h4-ok"}
