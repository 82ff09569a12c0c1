"""The suite's own rules (docs/testing.md, "The project's own suite"): `make test` runs it on
pytest-xdist workers with the module-scoped fixtures kept to one worker each, and no test
waits on the wall clock in long sleeps (a wait is in sim time, or a poll of a condition)."""

from __future__ import annotations

import ast
import re

import pytest

from tests import ROOT
from tests.conftest import shared_fixtures

LONGEST_SLEEP_S = 2.0  # a literal time.sleep in a test: a poll interval, never a wait


def test_make_test_runs_the_suite_on_xdist_workers_grouped_by_shared_fixtures():
    make = (ROOT / "Makefile").read_text()
    recipe = re.search(r"^test: .*\n\t(.+)$", make, re.M)
    assert recipe, "the Makefile has a test target"
    command = recipe.group(1)
    assert "-m pytest" in command and "-n $(TEST_WORKERS)" in command and "--dist loadgroup" in command
    workers = re.search(r"^TEST_WORKERS \?= (\d+)$", make, re.M)
    assert workers and int(workers.group(1)) >= 2


def test_tests_sharing_a_module_fixture_run_on_one_worker(request):
    """Every collected test of this session (the whole suite under `make test`): one with a
    module-scoped fixture is in its module's xdist group, every other test in none."""
    items = request.session.items
    assert request.node in items
    grouped = 0
    for item in items:
        groups = [m.args[0] for m in item.iter_markers("xdist_group")]
        if shared_fixtures(item):
            assert groups == [item.nodeid.split("::", 1)[0]], (item.nodeid, groups)
            grouped += 1
        else:
            assert groups == [], (item.nodeid, groups)
    assert not shared_fixtures(request.node)  # this test shares nothing: in no group
    if any(i.name == "test_a_module_fixture_puts_its_test_in_its_modules_group" for i in items):
        assert grouped, "the check saw no test with a module-scoped fixture: is it blind?"


@pytest.fixture(scope="module")
def once():
    return object()


def test_a_module_fixture_puts_its_test_in_its_modules_group(once, request):
    assert shared_fixtures(request.node) == ["once"]
    assert [m.args[0] for m in request.node.iter_markers("xdist_group")] == ["tests/test_suite_rules.py"]


def _sleeps(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "sleep" \
                and isinstance(node.func.value, ast.Name) and node.func.value.id == "time" and node.args:
            yield node


def test_no_test_sleeps_long_on_the_wall_clock():
    long = []
    for path in sorted((ROOT / "tests").glob("*.py")):
        for call in _sleeps(ast.parse(path.read_text())):
            arg = call.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, (int, float)) and arg.value > LONGEST_SLEEP_S:
                long.append(f"{path.name}:{call.lineno}: time.sleep({arg.value})")
    assert not long, "wall-clock sleeps: wait in sim time (truth.sleep, wait_until) or poll instead: " + \
        ", ".join(long)


def test_the_sleep_rule_sees_a_long_sleep():
    calls = list(_sleeps(ast.parse("import time\ntime.sleep(5)\ntime.sleep(0.1)\nx.sleep(9)\n")))
    assert [c.args[0].value for c in calls] == [5, 0.1]
