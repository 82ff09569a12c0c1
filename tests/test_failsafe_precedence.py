"""The failsafe decision as a table: every pair of triggers firing in the same step gives
the winner docs/failsafes.md documents (PX4's action precedence, ties to the row listed
first), and the commander acts on that one only (pure, no I/O)."""

from __future__ import annotations

import itertools
import math
import pathlib
import re
from dataclasses import replace
from types import SimpleNamespace

import pytest

from autopilot.guidance.commander import Commander
from autopilot.guidance.failsafe import CHECKS, Failsafes, Trigger
from autopilot.guidance.failsafe_params import PRECEDENCE, Action, FailsafeSettings
from autopilot.guidance.modes import Mode
from autopilot.guidance.rotor_failure import RotorFailure

T, WALL = 100.0, 500.0
# PX4's FailsafeBase::Action, lowest first (commander/failsafe/framework.h), by Action value
PX4_ORDER = ["none", "warning", "position mode", "altitude mode", "stabilized mode", "hold", "return",
             "land", "descend", "disarm", "terminate"]
# the rows of docs/failsafes.md "Precedence", in the order ties are broken
ROWS = ["battery", "motor failure", "rotor loss", "geofence", "data link", "manual control loss", "attitude failure",
        "position loss", "deferred action due", "offboard hold expired", "offboard loss"]


def _battery(fs, ctx):
    fs.settings = replace(fs.settings, battery_action=(Action.WARN, Action.LAND, Action.LAND))
    fs.battery(0.06, flying=True)  # critical


def _motor(fs, ctx):
    fs.settings = replace(fs.settings, actuator_action=Action.HOLD)
    fs.motor_failure("motor 1 off")


def _rotor(fs, ctx):
    RotorFailure.report(fs, Trigger(Action.LAND, "Motor 3 failure: landing"), 3)


def _geofence(fs, ctx):
    fs.settings = replace(fs.settings, fence_hor=5.0, fence_action=Action.WARN)
    ctx.pos = (10.0, 0.0, 2.0)


def _data_link(fs, ctx):
    fs.settings = replace(fs.settings, dl_loss_action=Action.DISARM)
    fs.gcs_seen = (T - 20.0, WALL - 20.0)


def _manual(fs, ctx):
    fs.manual_seen = (T - 5.0, WALL - 5.0)  # NAV_RCL_ACT default: RTL


def _attitude(fs, ctx):
    fs.settings = replace(fs.settings, flight_term_breaker=0)
    ctx.state = SimpleNamespace(phi=math.radians(80), theta=0.0)
    fs.attitude_bad_since = T - 1.0


def _position(fs, ctx):
    ctx.pos_valid = False  # no sticks: a level descent


def _deferred(fs, ctx):
    fs.deferred = (Trigger(Action.RTL, "Deferred return"), T - 0.1)


def _hold_expired(fs, ctx):
    ctx.mode = Mode.LOITER
    ctx.task.failsafe_since = T - 60.0


def _offboard(fs, ctx):
    fs.settings = replace(fs.settings, offboard_loss_action=Action.POSCTL)
    ctx.mode = Mode.OFFBOARD


# row -> (how to make it fire, the action it fires with, the start of its STATUSTEXT)
SETUPS = {
    "battery": (_battery, "land", "Critical battery"),
    "motor failure": (_motor, "hold", "Motor failure"),
    "rotor loss": (_rotor, "land", "Motor 3 failure"),
    "geofence": (_geofence, "warning", "Geofence breached"),
    "data link": (_data_link, "disarm", "Data link lost"),
    "manual control loss": (_manual, "return", "Manual control lost"),
    "attitude failure": (_attitude, "terminate", "Attitude failure"),
    "position loss": (_position, "descend", "Failsafe: no position"),
    "deferred action due": (_deferred, "return", "Deferred return"),
    "offboard hold expired": (_hold_expired, "land", "Failsafe: offboard lost"),
    "offboard loss": (_offboard, "position mode", "Failsafe: offboard lost"),
}
EXCLUSIVE = {frozenset({"offboard hold expired", "offboard loss"})}  # one needs LOITER, the other OFFBOARD


def context() -> SimpleNamespace:
    """What the failsafes read of the commander: armed, hovering at 2 m in AUTO.LOITER."""
    task = SimpleNamespace(failsafe_since=None, uses_position=lambda ctx: True)
    return SimpleNamespace(t=T, wall=WALL, armed=True, landed=False, pos=(0.0, 0.0, 2.0),
                           home=(0.0, 0.0, 0.0), state=SimpleNamespace(phi=0.0, theta=0.0),
                           mode=Mode.LOITER, pos_valid=True, task=task,
                           manual_alive=lambda wall: False, offboard_alive=lambda wall: False)


def decide(*rows: str):
    fs, ctx = Failsafes(FailsafeSettings()), context()
    for row in rows:
        SETUPS[row][0](fs, ctx)
    return fs.update(ctx)


def documented_winner(rows) -> str:
    return max(rows, key=lambda r: (PX4_ORDER.index(SETUPS[r][1]), -ROWS.index(r)))


@pytest.mark.parametrize("row", ROWS)
def test_each_trigger_alone_fires_its_action(row):
    d = decide(row)
    assert len(d.fired) == 1 and d.act.action.value == SETUPS[row][1]
    assert d.act.reason.startswith(SETUPS[row][2])


@pytest.mark.parametrize("a,b", [p for p in itertools.combinations(ROWS, 2) if frozenset(p) not in EXCLUSIVE])
def test_every_pair_of_simultaneous_triggers_gives_the_documented_winner(a, b):
    d = decide(a, b)
    winner = documented_winner((a, b))
    loser = b if winner == a else a
    assert len(d.fired) == 2, [t.reason for t in d.fired]
    assert d.act.action.value == SETUPS[winner][1] and d.act.reason.startswith(SETUPS[winner][2])
    assert d.winner in d.fired and any(t.reason.startswith(SETUPS[loser][2]) for t in d.fired if t is not d.winner)


def test_nothing_fires_on_a_quiet_step():
    d = decide()
    assert d.act is None and d.fired == ()


def test_the_code_and_the_doc_rank_the_actions_and_rows_as_px4_and_this_test():
    assert [a.value for a in PRECEDENCE] == PX4_ORDER
    doc = (pathlib.Path(__file__).parent.parent / "docs" / "failsafes.md").read_text()
    section = doc.split("## Precedence", 1)[1]
    ranked = re.findall(r"^\| (\d+) \| `(\w+)` \|", section, re.M)
    assert [name.lower() for _, name in ranked] == [a.name.lower() for a in PRECEDENCE]
    rows = re.findall(r"^\| [a-z]\. \| ([^|]+) \|", section, re.M)
    assert [r.strip() for r in rows] == ROWS
    assert [check.name for check in CHECKS] == ROWS


def test_the_commander_acts_on_the_winner_and_reports_the_other():
    from autopilot.params.spec import values_to
    from autopilot.params.table import BY_NAME

    values = {name: p.default for name, p in BY_NAME.items() if p.default is not None}
    c = Commander(failsafe=values_to(FailsafeSettings(), {**values, "COM_LOW_BAT_ACT": 2, "GF_MAX_HOR_DIST": 5.0}))
    c.on_state(0.0, (0.0,) * 12, True)
    c.arm()
    c.on_state(1.0, (0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), False)
    c.update(0.004)
    c.drain()
    c.on_battery(0.06)  # critical: land
    c.on_state(1.004, (8.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), False)  # and out of the fence: hold
    c.update(0.004)
    assert c.mode is Mode.LAND
    assert c.events == ["Critical battery: 6% remaining, Mode AUTO.LAND",
                        "Geofence breached (8.0 m from home, fence 5 m)"]


def test_a_lost_rotor_lands_whatever_comes_later_and_disarming_clears_it():
    """A rotor loss decided in one step is not undone by a later, lower-ranked trigger or a
    mode request (the descent drifts with the wind, so a fence breach is likely); what
    outranks LAND still acts; disarming forgets the loss and what was still pending."""
    from autopilot.guidance.types import NotNow
    from autopilot.params.spec import values_to
    from autopilot.params.table import BY_NAME

    values = {name: p.default for name, p in BY_NAME.items() if p.default is not None}
    c = Commander(failsafe=values_to(FailsafeSettings(), {**values, "GF_MAX_HOR_DIST": 5.0}))
    c.on_state(0.0, (0.0,) * 12, True)
    c.arm()
    c.on_state(1.0, (0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), False)
    c.update(0.004)
    RotorFailure.report(c.failsafes, Trigger(Action.LAND, "Motor 2 failure: landing"), 2)
    c.update(0.004)
    assert c.mode is Mode.LAND
    c.drain()
    c.on_state(1.004, (8.0, 0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), False)  # drifted out: hold
    c.update(0.004)
    assert c.mode is Mode.LAND
    assert c.events == ["Geofence breached (8.0 m from home, fence 5 m): ignored, motor 2 failed, landing"]
    for request in (lambda: c.set_mode(Mode.LOITER), lambda: c.set_mode(Mode.RTL), lambda: c.takeoff(None),
                    lambda: c.reposition((0.0, 0.0, 2.0), None), lambda: c.start_mission(None),
                    lambda: c.orbit(None, None, 3.0, None, None)):
        with pytest.raises(NotNow, match="motor 2 failed, landing"):
            request()
    assert c.mode is Mode.LAND
    c.set_mode(Mode.LAND)  # landing itself is never refused
    c.failsafes.pending["motor failure"] = [Trigger(Action.HOLD, "Motor failure")]  # queued, not decided
    c.disarm(force=True)
    assert c.failsafes.rotor_lost == 0 and c.failsafes.pending == {}
    c.update(0.004)
    assert not c.armed and c.mode is Mode.LOITER  # nothing left to act on a disarmed vehicle
