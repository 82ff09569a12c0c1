"""The flight stack flown in-process against the plant (no Zenoh, no sockets): offboard
setpoint types, the offboard-loss failsafe, DO_REPOSITION, missions, live parameters.

Deterministic: the "wall clock" handed to the stack is sim time (a client at --speed 1).
"""

from __future__ import annotations

import math

import pytest

from dataclasses import replace

from autopilot.control.cascade import BacksteppingCascade
from autopilot.flight import FlightStack
from autopilot.guidance.commander import Commander
from autopilot.guidance.failsafe_params import COM_OBL_RC_ACT
from autopilot.mavlink.params import ParamService
from autopilot.params import table
from autopilot.params.store import ParamStore
from autopilot.mavlink.mission import MissionItem, to_nav
from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import MissionState
from autopilot.mavlink.vehicle import DEFAULT_HOME
from autopilot.process import build_vehicle
from sil_contract import airframe, frames
from sil_contract.bus import wire
from simulator.world import World

AF = airframe.load(None)


class Sim:
    def __init__(self):
        self.world = World(AF)
        self.cmd = Commander()
        self.ctl = BacksteppingCascade(AF)
        self.vehicle = build_vehicle(1, [], self.cmd, AF)
        self.stack = FlightStack(self.cmd, self.ctl, self.vehicle)
        self.seq = 0
        self.run(0.1)

    @property
    def pos(self):
        X = self.world.X
        return (X[0], X[2], X[4])

    def run(self, seconds: float, every=None):
        end = self.world.t + seconds
        while self.world.t < end - 1e-9:
            w = self.world
            s = wire.StateSample(self.seq, w.t, w.X, w.w, w.landed)
            out = self.stack.control(s, wall=w.t)
            if every:
                every(self)
            w.advance(out.w)
            self.seq += 1

    def set_params(self, **values):
        """PARAM_SETs as the vehicle applies them: validated, built, applied (all or nothing)."""
        store = ParamStore(defaults=table.defaults(AF))
        store.set_many(values, validate=ParamService(store, AF, self.cmd, self.ctl).configure)

    def takeoff(self, alt=2.5):
        self.cmd.arm()
        self.cmd.takeoff(alt)
        self.run(8.0)
        assert abs(self.pos[2] - alt) < 0.1 and self.cmd.mode is Mode.LOITER

    def stream(self, **sp):
        """A setpoint re-sent every step (a live stream), NWU values, None = ignored."""
        def send(s):
            s.cmd.offboard_setpoint(sp.get("pos", (None,) * 3), sp.get("yaw"), s.world.t,
                                    sp.get("vel", (None,) * 3), sp.get("acc", (None,) * 3),
                                    sp.get("yaw_rate"))
        return send


def test_offboard_velocity_only_setpoint_flies_that_velocity():
    s = Sim()
    s.takeoff()
    send = s.stream(vel=(1.0, 0.0, 0.0), pos=(None, None, 2.5))
    send(s)
    s.cmd.set_mode(Mode.OFFBOARD, s.world.t)
    x0 = s.pos[0]
    s.run(5.0, every=send)
    vx = s.world.X[1]
    assert vx == pytest.approx(1.0, abs=0.1)  # integrated position target: no drift-back
    assert s.pos[0] - x0 > 3.5 and abs(s.pos[2] - 2.5) < 0.2


def test_body_frame_velocity_follows_the_heading_and_yaw_rate_turns():
    s = Sim()
    s.takeoff()
    psi = frames.yaw_ned_to_paper(math.radians(90))  # face east
    send = s.stream(pos=(s.pos[0], s.pos[1], 2.5), yaw=psi)
    send(s)
    s.cmd.set_mode(Mode.OFFBOARD, s.world.t)
    s.run(4.0, every=send)
    # MAV_FRAME_BODY_NED forward 1 m/s -> east in NED = -y in NWU
    vel = frames.body_ned_to_nwu((1.0, 0.0, 0.0), s.world.X[10])
    send = s.stream(vel=vel, pos=(None, None, 2.5))
    y0 = s.pos[1]
    s.run(4.0, every=send)
    assert y0 - s.pos[1] > 2.5  # went east
    yaw0 = s.world.X[10]
    s.run(2.0, every=s.stream(vel=(0.0, 0.0, 0.0), pos=(None, None, 2.5), yaw_rate=0.5))
    s.run(3.0, every=s.stream(vel=(0.0, 0.0, 0.0), pos=(None, None, 2.5), yaw_rate=0.0))
    # 2 s at 0.5 rad/s integrated a 1 rad turn of the target; the heading follows it
    assert frames.wrap_pi(s.world.X[10] - yaw0) == pytest.approx(1.0, abs=0.1)


def test_offboard_stream_loss_holds_then_lands():
    s = Sim()
    s.takeoff()
    s.set_params(SIL_OBL_LAND_T=3.0)
    send = s.stream(pos=(1.0, 0.0, 2.5))
    send(s)
    s.cmd.set_mode(Mode.OFFBOARD, s.world.t)
    s.run(2.0, every=send)
    t_stop = s.world.t
    s.run(1.5)  # stream stops: COM_OF_LOSS_T = 1 s
    assert s.cmd.mode is Mode.LOITER
    assert any("offboard lost" in e for e in s.cmd.events)
    s.run(3.0)  # the hold began ~1 s after the last setpoint; SIL_OBL_LAND_T = 3 s later: land
    assert s.cmd.mode is Mode.LAND and s.world.t - t_stop < 1.0 + 3.0 + 0.6
    s.run(10.0)
    assert s.world.landed and not s.cmd.armed


def test_offboard_needs_a_live_stream_to_enter():
    s = Sim()
    s.takeoff()
    from autopilot.guidance.types import Rejected
    with pytest.raises(Rejected):
        s.cmd.set_mode(Mode.OFFBOARD, s.world.t)


def test_reposition_holds_at_the_new_point():
    s = Sim()
    s.takeoff()
    s.cmd.reposition((3.0, -1.0, None), None)
    s.run(10.0)
    assert math.dist(s.pos, (3.0, -1.0, 2.5)) < 0.15 and s.cmd.mode is Mode.LOITER


def _wp(seq, n, e, alt=3.0, cmd=16, p1=0.0, p2=0.0):
    lat, lon, _ = frames.ned_to_geodetic(DEFAULT_HOME, (n, e, 0.0))
    return MissionItem(seq, 6, cmd, 0, 1, p1, p2, 0.0, math.nan, int(round(lat * 1e7)),
                       int(round(lon * 1e7)), alt)


def test_mission_takes_off_flies_jumps_waits_changes_speed_and_lands():
    s = Sim()
    items = [
        MissionItem(0, 3, 22, 0, 1, 0, 0, 0, math.nan, 0, 0, 3.0),  # NAV_TAKEOFF 3 m
        MissionItem(1, 2, 178, 0, 1, 1, 1.0, -1, 0, 0, 0, 0),  # DO_CHANGE_SPEED 1 m/s
        _wp(2, 2.0, 0.0),
        _wp(3, 2.0, 2.0, cmd=19, p1=2.0),  # NAV_LOITER_TIME 2 s
        MissionItem(4, 2, 177, 0, 1, 2, 1, 0, 0, 0, 0, 0),  # DO_JUMP to 2, once
        MissionItem(5, 2, 203, 0, 1, 0, 0, 0, 0, 0, 0, 0),  # camera: skipped, reported
        MissionItem(6, 2, 93, 0, 1, 1.0, -1, -1, -1, 0, 0, 0),  # NAV_DELAY 1 s
        MissionItem(7, 6, 21, 0, 1, 0, 0, 0, math.nan, 0, 0, 0),  # NAV_LAND here
    ]
    s.cmd.mission_changed([to_nav(it, DEFAULT_HOME) for it in items])
    s.cmd.set_mode(Mode.MISSION)
    s.cmd.arm()
    seen_speed = []
    s.run(60.0, every=lambda s: seen_speed.append(s.stack.guidance.speed))
    nav = s.cmd.nav
    assert nav.state is MissionState.COMPLETE and s.world.landed and not s.cmd.armed
    assert nav.reached == [0, 1, 2, 3, 2, 3, 6, 7]  # jump flown once; skipped item unreached
    assert 1.0 in seen_speed
    assert any("command 203 unsupported" in e for e in s.cmd.events)
    assert math.dist(s.pos[:2], (2.0, -2.0)) < 0.4  # landed where the last waypoint was


def test_a_parameter_change_changes_the_flight_live():
    climbs = []
    for vmax in (1.5, 0.5):
        s = Sim()
        s.set_params(MPC_Z_VEL_MAX_UP=vmax)
        s.cmd.arm()
        s.cmd.takeoff(2.5)
        s.run(2.0)
        climbs.append(s.pos[2])
    assert climbs[0] > 1.5 and climbs[1] < 1.1  # the slower limit climbs slower


@pytest.mark.parametrize("action,mode", [(3, Mode.RTL), (4, Mode.LAND), (5, Mode.LOITER)])
def test_offboard_loss_action_follows_com_obl_rc_act(action, mode):
    s = Sim()
    s.takeoff()
    s.cmd.configure(failsafe=replace(s.cmd.failsafes.settings, offboard_loss_action=COM_OBL_RC_ACT[action]))
    send = s.stream(pos=(2.0, 0.0, 2.5))
    send(s)
    s.cmd.set_mode(Mode.OFFBOARD, s.world.t)
    s.run(1.0, every=send)
    s.run(1.2)
    assert s.cmd.mode is mode


def test_a_gain_change_changes_the_flight_live():
    """Softer altitude gains (BS_CZ1, BS_CZ2) track the same climb reference worse."""
    lag = []
    for cz1, cz2 in ((3.0, 5.0), (0.6, 1.0)):
        s = Sim()
        s.set_params(BS_CZ1=cz1, BS_CZ2=cz2)
        assert (s.ctl.gains.Cz1, s.ctl.gains.Cz2) == (cz1, cz2)
        s.cmd.arm()
        s.cmd.takeoff(2.5)
        worst = [0.0]
        s.run(3.0, every=lambda s: worst.__setitem__(0, max(worst[0], abs(
            s.stack.last_output.ref_pos[2] - s.pos[2]) if s.stack.last_output else 0.0)))
        lag.append(worst[0])
    assert lag[1] > 2 * lag[0], lag
