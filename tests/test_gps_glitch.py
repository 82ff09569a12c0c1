"""The GPS model's scheduled glitch (ArduPilot SITL's SIM_GPS_GLITCH_X/Y/Z; docs/sensors.md
"The GPS"): the fixes measured in the glitch's window are off by its NED offset, delivered
one latency later, the velocity untouched; no offset is no glitch, to the last bit."""

from __future__ import annotations

import math

import pytest

from sil_contract import airframe, frames
from simulator import worldconfig
from simulator.world import World

AF = airframe.load()
HOME = (47.397742, 8.545594, 488.0)


def fixes(world_map: dict, seconds: float = 6.0, seed: int = 11) -> list[tuple]:
    """(delivery time, NED position, velocity, sample) of every fix of a vehicle resting on
    the ground at the origin, in the world of ``world_map``."""
    w = World(AF, estimator="ekf", seed=seed, config=worldconfig.from_mapping(world_map, "glitch"))
    out = []
    for _ in range(int(round(seconds * 250))):
        f = w.sensor_frame()
        if f.gps is not None:
            out.append((w.t, frames.geodetic_to_ned(HOME, f.gps.lat, f.gps.lon, f.gps.alt), f.gps.vel, f.gps))
        w.advance((0.0,) * 4)
    return out


def test_a_glitch_moves_the_fixes_of_its_window_by_its_offset_one_latency_late():
    base = {"gps": {"noise_h": 0.3, "noise_v": 0.4, "drift_h": 0.2, "vel_noise_h": 0.05}}
    glitch = {"gps": {**base["gps"], "glitch_north": 20.0, "glitch_east": -5.0, "glitch_down": 2.0,
                      "glitch_time": 2.0, "glitch_duration": 1.5}}
    a, b = fixes(base), fixes(glitch)
    assert len(a) == len(b) == 59  # 10 Hz over 6 s, the first 112 ms late
    moved = []
    for (t, p, v, s), (t2, p2, v2, s2) in zip(a, b):
        assert t == t2 and v == v2 and (s.fix, s.satellites, s.eph, s.epv) == (s2.fix, s2.satellites, s2.eph, s2.epv)
        d = tuple(y - x for x, y in zip(p, p2))
        if d == (0.0, 0.0, 0.0):
            assert s == s2  # outside the window: the very same fix
        else:
            assert d == pytest.approx((20.0, -5.0, 2.0), abs=1e-6)
            moved.append(t)
    # measured at the epochs 2.0 .. 3.4 s (3.5 is the end: excluded), each delivered 110 ms
    # later on the 4 ms grid (112 ms): 15 fixes
    assert len(moved) == 15
    assert moved[0] == pytest.approx(2.112) and moved[-1] == pytest.approx(3.512)


def test_a_glitch_of_duration_0_lasts_to_the_end_and_no_offset_is_no_glitch():
    base = {"gps": {"noise_h": 0.3, "drift_v": 0.3}}
    a = fixes(base, 4.0)
    b = fixes({"gps": {**base["gps"], "glitch_east": 7.5, "glitch_time": 1.0}}, 4.0)
    late = [tb for (ta, pa, _, _), (tb, pb, _, _) in zip(a, b) if pb[1] - pa[1] > 7.0]
    assert late[0] == pytest.approx(1.112) and late[-1] == b[-1][0] and len(late) == len(b) - 10
    # a timed window with no offset changes nothing: the same fixes, bit for bit
    c = fixes({"gps": {**base["gps"], "glitch_time": 1.0, "glitch_duration": 2.0}}, 4.0)
    assert [repr(x) for x in a] == [repr(x) for x in c]


def test_glitch_keys_are_checked_like_every_sensor_parameter():
    with pytest.raises(worldconfig.WorldError, match=r"\[gps\].*glitch_north must be a number in -1000\.\.1000"):
        worldconfig.from_mapping({"gps": {"glitch_north": 5000.0}})
    with pytest.raises(worldconfig.WorldError, match=r"glitch_duration"):
        worldconfig.from_mapping({"gps": {"glitch_duration": -1.0}})
    with pytest.raises(worldconfig.WorldError, match=r"glitch_time"):
        worldconfig.from_mapping({"gps": {"glitch_time": math.inf}})
    g = worldconfig.from_mapping({"gps": {"glitch_down": -3.0, "glitch_time": 4.0}}).sensors.gps
    assert g.glitch == (0.0, 0.0, -3.0) and not g.glitched(3.9) and g.glitched(4.0) and g.glitched(1e5)
    assert worldconfig.load("moderate").sensors.gps.glitch is None
