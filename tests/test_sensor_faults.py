"""Sensor failure injection as PX4 has it (issue 20): every FAILURE_TYPE on every sensor,
acted on by the simulator's sensor models, and the sensor block's codec."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from sil_contract import airframe
from sil_contract.bus import wire
from sil_contract.sensing import GPS_FIX_NONE, BaroSample, GpsSample, ImuSample, MagSample, SensorFrame
from simulator import worldconfig
from simulator.world import World

AF = airframe.load()
MODES = {"off": wire.FAULT_OFF, "stuck": wire.FAULT_STUCK, "garbage": wire.FAULT_GARBAGE,
         "wrong": wire.FAULT_WRONG, "slow": wire.FAULT_SLOW, "delayed": wire.FAULT_DELAYED,
         "intermittent": wire.FAULT_INTERMITTENT}
SENSORS = ("gyro", "accel", "baro", "mag", "gps")
PERIODS = 1000  # 4 s


def value(sensor: str, f: SensorFrame):
    """The reading one sensor delivered in a frame (None: nothing new)."""
    if sensor == "gyro":
        return f.imu.gyro
    if sensor == "accel":
        return f.imu.accel
    part = getattr(f, sensor)
    if part is None:
        return None
    return {"baro": lambda p: (p.alt,), "mag": lambda p: p.field,
            "gps": lambda p: (p.lat, p.lon, p.alt, p.fix)}[sensor](part)


def fly(sensor: str | None, mode: int = wire.FAULT_OK, val: float = 0.0, seed: int = 1):
    """Hovering-ish in the moderate world; the fault injected at t = 1 s; the readings after it."""
    w = World(AF, estimator="ekf", config=worldconfig.load("moderate"), seed=seed)
    X = list(w.X)
    X[4], X[1] = 5.0, 1.0  # airborne, moving north at 1 m/s: every sensor's reading changes
    w.X, w.landed = type(w.X).of(tuple(X)), False
    out, dang = [], []
    for k in range(PERIODS):
        if k == 250 and sensor is not None:
            w.inject(wire.FaultCommand(1, **{sensor: (mode, val)}))
        f = w.sensor_frame()
        if k >= 250:
            out.append((w.t, value(sensor or "gyro", f)))
            dang.append(f.imu.dang if sensor != "accel" else f.imu.dvel)
        w.advance((AF.w_hover,) * 4, wind=(1.0, 0.0, 0.0))
    return out, dang


def present(out):
    return [(t, v) for t, v in out if v is not None and not (isinstance(v[0], float) and math.isnan(v[0]))]


@pytest.mark.parametrize("sensor", SENSORS)
@pytest.mark.parametrize("name", list(MODES))
def test_every_failure_type_acts_on_every_sensor(sensor, name):
    mode = MODES[name]
    healthy, _ = fly(sensor, wire.FAULT_OK)
    faulty, dang = fly(sensor, mode)
    ok, bad = present(healthy), present(faulty)
    if name == "off":
        if sensor == "gps":  # a receiver without signal: fixes keep coming, with no fix
            assert bad and all(v[3] == GPS_FIX_NONE for _, v in bad)
        else:
            assert bad == []
            if sensor in ("gyro", "accel"):
                assert all(math.isnan(d[0]) for d in dang)  # nothing to integrate either
    elif name == "stuck":
        assert len(bad) == len(ok) and len({v for _, v in bad}) == 1
    elif name == "garbage":
        assert len(bad) == len(ok)
        err = np.array([np.subtract(b[:3], o[:3]) for (_, b), (_, o) in zip(bad, ok)])
        big = {"gyro": 0.1, "accel": 1.0, "baro": 2.0, "mag": 0.1, "gps": 1e-4}[sensor]  # gps: degrees
        assert np.abs(err).max() > big
    elif name == "wrong":
        d = np.array([np.subtract(b[:3], o[:3]) for (_, b), (_, o) in zip(bad, ok)])
        if sensor == "gps":  # SIL_FI_GPS_OFS-like default: 5 m north
            assert d[:, 0] == pytest.approx(5.0 / 6378137.0 * 180.0 / math.pi, rel=1e-3) and abs(d[:, 1]).max() < 1e-12
        else:
            off = {"gyro": 0.5, "accel": 5.0, "baro": 10.0, "mag": 0.2}[sensor]
            assert d[:, :1] == pytest.approx(off, rel=1e-3, abs=1e-6)
    elif name == "slow":  # a fifth of the readings (the IMU holds its raw sample between them)
        if sensor in ("gyro", "accel"):
            assert len({v for _, v in bad}) == pytest.approx(len(ok) / 5, abs=1)
        else:
            assert len(bad) == pytest.approx(len(ok) / 5, abs=1)
    elif name == "delayed":  # 0.5 s later: the same readings, shifted
        if sensor in ("gyro", "accel"):
            assert [v for _, v in bad[:50]] == [v for _, v in ok[:50]] and bad[0][0] > ok[0][0] + 0.49
        else:
            assert bad[0][0] >= ok[0][0] + 0.5 - 1e-9 and [v for _, v in bad][:5] == [v for _, v in ok][:5]
    elif name == "intermittent":  # half of them (binomial: within 4 sigma), seeded
        assert 0 < len(bad) < len(ok) and abs(len(bad) - len(ok) / 2) <= 2.0 * math.sqrt(len(ok))
        again, _ = fly(sensor, mode)
        assert present(again) == bad


def test_a_fault_cleared_gives_the_sensor_back_and_faults_do_not_touch_each_other():
    w = World(AF, estimator="ekf", seed=2)
    w.inject(wire.FaultCommand(1, baro=(wire.FAULT_OFF, 0.0)))
    frames = [w.sensor_frame() for _ in range(1) for _ in [w.advance((0.0,) * 4)]] + \
        [(w.advance((0.0,) * 4), w.sensor_frame())[1] for _ in range(20)]
    assert all(f.baro is None for f in frames) and any(f.mag is not None for f in frames)
    w.inject(wire.FaultCommand(2))
    got = [(w.advance((0.0,) * 4), w.sensor_frame())[1].baro for _ in range(10)]
    assert sum(b is not None for b in got) == 2


def test_truth_path_faults_still_act_with_estimator_truth():
    w = World(AF)
    w.inject(wire.FaultCommand(1, gps=(wire.FAULT_WRONG, 3.0), gyro=(wire.FAULT_STUCK, 0.0)))
    X, _, _ = w.sense()
    assert X[0] == w.X[0] + 3.0 and w.pos_valid


# --- the codec ----------------------------------------------------------------------------------

IMU = ImuSample(0.004, (1e-3, -2e-3, 3e-4), (0.01, 0.02, -0.0392), (0.25, -0.5, 0.075),
                (2.5, 5.0, -9.8), 31.5, (0, 2, 4))
BARO = BaroSample(95598.25, 11.8, 488.01)
MAG = MagSample((0.2138, 0.0119, 0.4295))
GPS = GpsSample(3, 12, 47.397742123456, 8.545594987654, 490.25, (1.5, -0.25, 0.125), 0.5, 0.8, 0.1)


@pytest.mark.parametrize("parts", [(None, None, None), (BARO, None, None), (None, MAG, None),
                                   (None, None, GPS), (BARO, MAG, GPS)])
def test_sensor_block_round_trips_bit_exact(parts):
    f = SensorFrame(IMU, *parts)
    s = wire.StateSample(5, 1.02, (math.nan,) * 12, (200.0, 201.0, 202.0, 203.0), landed=False,
                         battery=(11.9, 5.2, 130.5, 0.94), sensors=f, has_state=False)
    data = s.encode()
    d = wire.StateSample.decode(data)
    assert d.sensors == f and not d.has_state and all(math.isnan(x) for x in d.x)
    assert d.w == s.w and d.battery == s.battery and d.encode() == data
    assert d.sensors.gps is None or d.sensors.gps.lat == GPS.lat  # degrees as float64: no rounding
    plain = wire.StateSample(5, 1.02, (0.5,) * 12, (0.0,) * 4, battery=(12.0, 1.0, 2.0, 0.5))
    assert wire.StateSample.decode(plain.encode()) == plain and plain.sensors is None and plain.has_state


def test_sensor_block_refusals_name_the_problem():
    data = wire.StateSample(5, 1.0, (0.0,) * 12, (0.0,) * 4, sensors=SensorFrame(IMU, BARO, None, GPS)).encode()
    with pytest.raises(wire.CodecError, match="expected .* for its sensor flags"):
        wire.StateSample.decode(data[:-1])
    with pytest.raises(wire.CodecError, match="expected"):
        wire.StateSample.decode(data + b"\x00")
    flags = struct.unpack_from("<H", data, 2)[0]
    lying = bytearray(data)
    struct.pack_into("<H", lying, 2, flags | wire.STATE_FLAG_MAG)  # claims a part it does not carry
    with pytest.raises(wire.CodecError, match="sensor flags"):
        wire.StateSample.decode(bytes(lying))
    bare = bytearray(wire.StateSample(5, 1.0, (0.0,) * 12, (0.0,) * 4).encode())
    struct.pack_into("<H", bare, 2, wire.STATE_FLAG_GPS)  # a part without the sensor block
    with pytest.raises(wire.CodecError, match="bytes"):
        wire.StateSample.decode(bytes(bare))
    with pytest.raises(wire.CodecError, match="version 2, this build speaks 3"):
        wire.StateSample.decode(data[:1] + b"\x02" + data[2:])
