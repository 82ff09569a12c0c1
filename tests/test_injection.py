"""Failure injection: the autopilot's table and its failsafes (pure), the bus message, and the
simulator applying it (rotor efficiency and stuck rotors, sensor faults, battery)."""

from __future__ import annotations

import math

import pytest

from autopilot.guidance import injection as fi
from autopilot.guidance.types import NotNow, Rejected, Unsupported
from autopilot.guidance.modes import Mode
from autopilot.mavlink.commands import execute
from sil_contract import airframe
from sil_contract.bus import wire
from simulator.world import World
from tests.test_commander import PARAM_DEFAULTS, at
from tests.test_commander import flying_commander as _flying
from tests.test_commands import ctx, long

AF = airframe.load(None)
INJECT = 420


def flying_commander(**params):
    """Hovering at 2 m; failsafe and injection parameters set."""
    from autopilot.params.spec import values_to
    c = _flying(**{k: v for k, v in params.items() if not k.startswith(("SYS_FAILURE", "SIL_FI"))})
    c.configure(injection=values_to(fi.InjectionSettings(), {**PARAM_DEFAULTS, **params}))
    return c


def test_injection_is_gated_validated_and_acked_with_the_right_result():
    c = flying_commander()
    with pytest.raises(Rejected, match="SYS_FAILURE_EN") as e:
        c.inject_failure(fi.MOTOR, fi.OFF, 1, True)
    assert type(e.value) is Rejected  # DENIED, as PX4
    c = flying_commander(SYS_FAILURE_EN=1)
    for unit, kind, inst in ((99, 1, 0), (fi.ACCEL, 8, 0), (fi.MOTOR, fi.INTERMITTENT, 1),
                             (fi.MOTOR, fi.OFF, 5), (fi.BATTERY, fi.OFF, 2)):
        with pytest.raises(Unsupported):
            c.inject_failure(unit, kind, inst, True)
    with pytest.raises(NotNow, match="no simulator"):
        c.inject_failure(fi.GPS, fi.OFF, 0, False)
    with pytest.raises(Rejected, match="integers"):
        execute(long(INJECT, 101, math.nan, 1), ctx(c))
    assert execute(long(INJECT, fi.MOTOR, fi.WRONG, 2), ctx(c)).result == 0
    t = c.injection.table()
    assert t.motors[1] == (wire.FAULT_WRONG, 0.5) and t.motors[0] == (wire.FAULT_OK, 1.0) and t.seq == 1
    c.inject_failure(fi.RC_SIGNAL, fi.OFF, 0, False)  # autopilot-local: no simulator needed
    assert c.injection.rc_off and c.injection.table().seq == 1


def test_outgoing_sends_the_table_on_change_and_once_a_second():
    inj = fi.Injection()
    assert wire.FaultCommand.decode(inj.outgoing(0.0)).healthy  # at start: no faults
    assert inj.outgoing(0.05) is None
    inj.inject(fi.GPS, fi.WRONG, 0, fi.InjectionSettings(enabled=1), True)
    first = inj.outgoing(0.1)
    assert wire.FaultCommand.decode(first).gps == (wire.FAULT_WRONG, 5.0)
    assert inj.outgoing(0.5) is None and inj.outgoing(1.2) == first


@pytest.mark.parametrize("act,mode", [(0, Mode.LOITER), (2, Mode.LAND), (3, Mode.RTL)])
def test_a_known_motor_failure_applies_com_act_fail_act(act, mode):
    c = flying_commander(SYS_FAILURE_EN=1, COM_ACT_FAIL_ACT=act)
    c.inject_failure(fi.MOTOR, fi.WRONG, 3, True)
    c.update(0.004)  # decided at the next control step
    assert c.mode is mode and any("Motor failure (motor 3 wrong)" in e for e in c.events)


@pytest.mark.parametrize("breaker,armed,mode", [(121212, True, Mode.LOITER), (0, False, Mode.TERMINATION)])
def test_attitude_failure_terminates_only_with_the_circuit_breaker_off(breaker, armed, mode):
    c = flying_commander(CBRK_FLIGHTTERM=breaker)
    tilted = lambda t: c.on_state(t, at(2.0)[:6] + (math.radians(70),) + at(2.0)[7:], False)  # noqa: E731
    tilted(1.1)
    c.update(0.004)
    tilted(1.35)
    c.update(0.004)
    assert c.armed  # 0.25 s < FD_FAIL_R_TTRI
    tilted(1.45)
    c.update(0.004)
    assert c.armed is armed and c.mode is mode and any("Attitude failure" in e for e in c.events)
    assert c.terminated is (not armed)


def test_position_loss_descends_level_or_falls_to_altctl_with_sticks():
    from autopilot.guidance.manual import Sticks
    c = flying_commander()
    c.on_state(1.1, at(2.0), False, pos_valid=False)
    g = c.update(0.004)
    assert c.mode is Mode.LAND and g.att == (0.0, 0.0, c.task.yaw) and g.z_ref[1] < 0
    with pytest.raises(NotNow, match="no position"):
        c.set_mode(Mode.LOITER)
    c = flying_commander(COM_RC_LOSS_T=10.0)
    c.manual_input(Sticks(), wall=1.0)
    c.on_state(1.1, at(2.0), False, pos_valid=False)
    c.update(0.004, wall=1.1)
    assert c.mode is Mode.ALTCTL


def test_the_simulator_applies_injected_rotor_sensor_and_battery_faults():
    w = World(AF)
    hover = (AF.w_hover,) * 4
    w.inject(wire.FaultCommand(1, ((wire.FAULT_OFF, 0.0), (wire.FAULT_WRONG, 0.5), (wire.FAULT_STUCK, 1.0),
                                   (wire.FAULT_OK, 1.0))))
    assert w.rotors.at(0) == (0.0, 0.5, 1.0, 1.0) and w.rotors.stuck == (False, False, True, False)
    w.advance(hover)
    assert w.w[2] == 0.0 and w.w[0] == pytest.approx(AF.w_hover)  # rotor 3 stuck at rest
    w.inject(wire.FaultCommand(2, gps=(wire.FAULT_OFF, 0.0), gyro=(wire.FAULT_STUCK, 0.0), battery=wire.FAULT_OFF))
    X, _, _ = w.sense()
    assert not w.pos_valid
    assert w.injected.battery((12.0, 5.0, 100.0, 0.9)) == (9.0, 5.0, 100.0, 0.0)
    w.inject(wire.FaultCommand(3))  # all healthy again
    X, _, _ = w.sense()
    assert w.pos_valid and w.rotors.plain


@pytest.mark.parametrize("unit,field", [(fi.GYRO, "gyro"), (fi.ACCEL, "accel"), (fi.MAG, "mag"),
                                        (fi.BARO, "baro"), (fi.GPS, "gps")])
def test_every_failure_type_of_every_sensor_reaches_the_table(unit, field):
    settings = fi.InjectionSettings(enabled=1, gps_offset=7.5)
    inj = fi.Injection()
    for kind in (fi.OFF, fi.STUCK, fi.GARBAGE, fi.WRONG, fi.SLOW, fi.DELAYED, fi.INTERMITTENT, fi.OK):
        assert inj.inject(unit, kind, 1 if kind == fi.SLOW else 0, settings, True).startswith("Injected: ")
        table = wire.FaultCommand.decode(inj.table().encode())
        want = 7.5 if unit == fi.GPS and kind == fi.WRONG else 0.0  # 0: the simulator's default
        assert getattr(table, field) == (kind, want)
        others = [getattr(table, f) for f in ("gyro", "accel", "mag", "baro", "gps") if f != field]
        assert all(o == (wire.FAULT_OK, 0.0) for o in others)
    assert table.healthy
    with pytest.raises(fi.InjectionError, match="instance 2"):
        inj.inject(unit, fi.OFF, 2, settings, True)
