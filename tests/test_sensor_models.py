"""The simulator's sensor models (issue 20): statistics against their parameters, the IMU's
exact integrals of the plant's physics steps, determinism, every failure type on every
sensor, and the truth path left as it was (docs/sensors.md)."""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest

from sil_contract import airframe, frames
from sil_contract.sensing import GPS_FIX_3D
from simulator import worldconfig
from simulator.baro import Baro, BaroParams, isa_altitude, isa_pressure
from simulator.gps import Gps, GpsParams
from simulator.imu import Imu, ImuParams, advance_period_imu, imu_step_truth
from simulator.mag import Mag, MagParams
from simulator.plant import NEVER, advance_period
from simulator.sensorsuite import SensorConfig
from simulator.world import World

AF = airframe.load()
G0 = AF.g
HOME = (47.397742, 8.545594, 488.0)
DT, N = 0.001, 4
T = DT * N
MOD = worldconfig.load("moderate")


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def imu(p: ImuParams, seed: int = 0) -> Imu:
    return Imu(p, rng(seed), DT, N, AF.w_hover, (rng(seed + 100), rng(seed + 200)))


def still(sensor: Imu) -> tuple:
    return sensor.rest_truth(tuple([0.0] * 12), G0)


def allan(theta: np.ndarray, tau_n: int, dt: float) -> float:
    """Overlapping Allan deviation of a rate from its integral samples ``theta`` (cumulative)."""
    t = theta
    d = t[2 * tau_n:] - 2.0 * t[tau_n:-tau_n] + t[:-2 * tau_n]
    tau = tau_n * dt
    return math.sqrt(np.mean(d * d) / (2.0 * tau * tau))


# --- the IMU ----------------------------------------------------------------------------------

def test_imu_kernel_steps_the_plant_bit_for_bit_and_sums_its_physics_steps():
    rnd = random.Random(3)
    P = AF.vector
    vib = (0.2, 0.002, 1.0 / AF.w_hover ** 2, 156.9)
    for _ in range(60):
        X = tuple(rnd.uniform(-2, 2) for _ in range(12))
        X = X[:4] + (rnd.uniform(0.0, 3.0),) + X[5:]
        w = tuple(rnd.uniform(0, 340) for _ in range(4))
        cmd = tuple(rnd.uniform(-10, 400) for _ in range(4))
        args = (X, w, rnd.random() < 0.3, cmd, rnd.randrange(50), rnd.choice((1, 4)), DT,
                rnd.choice((1.0, 0.0328)), P, True, (1.0, -2.0, 0.1), (1.0,) * 4, (1.0, 0.5, 1.0, 1.0),
                rnd.choice((NEVER, 20)), (1.0,) * 4, (False, rnd.random() < 0.2, False, False))
        ref = advance_period(*args)
        got = advance_period_imu(*args, (0.1, 0.2, 0.3, 0.4), vib)
        assert got[:3] == ref  # the same plant, to the last bit
        # the sums are those of the per-step truth (the delay-line path's kernel), step by step
        Xs, ws, landed, sums, phase = X, w, args[2], [0.0] * 6, (0.1, 0.2, 0.3, 0.4)
        for i in range(args[5]):
            X0 = Xs
            Xs, ws, landed = advance_period(Xs, ws, landed, cmd, args[4] + i, 1, DT, *args[7:])
            phase, g, a = imu_step_truth(X0, Xs, ws, phase, vib, DT, AF.g)
            sums = [s + v * DT for s, v in zip(sums, g + a)]
        assert Xs == got[0] and phase == got[3]
        assert got[4] == tuple(sums[:3]) and got[5] == tuple(sums[3:]) and got[6] == g and got[7] == a


def test_ideal_imu_reads_gravity_at_rest_and_integrates_a_constant_rotation_exactly():
    s = imu(ImuParams())
    smp = s.period(still(s))
    assert smp.dang == (0.0, 0.0, 0.0) and smp.dvel == pytest.approx((0.0, 0.0, -G0 * T))
    assert smp.accel == pytest.approx((0.0, 0.0, -G0)) and smp.dt == T
    w = World(AF, estimator="ekf")
    X = list(w.X)
    X[4], X[11] = 5.0, 0.3  # in the air, yawing at 0.3 rad/s (paper psi' > 0: FRD r < 0)
    w.X = type(w.X).of(tuple(X))
    w.landed = False
    w.advance((AF.w_hover,) * 4)
    f = w.sensor_frame().imu
    assert f.dang[2] == pytest.approx(-0.3 * T, rel=1e-3) and f.gyro[2] == pytest.approx(-0.3, rel=1e-3)
    assert f.dvel[2] == pytest.approx(-AF.b * 4 * AF.w_hover ** 2 / AF.m * T, rel=1e-2)  # thrust only


def test_gyro_allan_deviation_at_one_second_is_the_noise_density():
    N_d = 1.8665e-4
    s = imu(ImuParams(gyro_noise_density=N_d), seed=5)
    truth = still(s)
    dang = np.array([s.period(truth).dang for _ in range(75_000)])  # 300 s
    theta = np.concatenate([[0.0], np.cumsum(dang[:, 0])])
    assert allan(theta, 250, T) == pytest.approx(N_d, rel=0.15)  # tau = 1 s: N / sqrt(1 s)
    assert allan(theta, 2500, T) == pytest.approx(N_d / math.sqrt(10.0), rel=0.3)
    raw = np.array([s.period(truth).gyro[1] for _ in range(20_000)])
    assert raw.std() == pytest.approx(N_d / math.sqrt(DT), rel=0.05)  # one physics-rate sample


def test_gyro_bias_instability_plateau_has_the_order_the_parameters_give():
    N_d, K = 1.8665e-4, 3.8785e-5
    s = imu(ImuParams(gyro_noise_density=N_d, gyro_bias_walk=K), seed=9)
    truth = still(s)
    theta = np.concatenate([[0.0], np.cumsum([s.period(truth).dang[0] for _ in range(250_000)])])  # 1000 s
    taus = [250 * k for k in (1, 2, 4, 8, 16, 32, 64)]
    adev = [allan(theta, n, T) for n in taus]
    floor = math.sqrt(2.0 * N_d * K / math.sqrt(3.0))  # min of N^2/tau + K^2 tau / 3
    assert floor / 2.0 < min(adev) < floor * 2.0
    assert adev[0] > min(adev) < adev[-1]  # falls (white noise) then rises (random walk)


def test_accelerometer_noise_turn_on_bias_scale_and_clipping():
    p = ImuParams(accel_noise_density=1.86e-3)
    s = imu(p, seed=2)
    dv = np.array([s.period(still(s)).dvel for _ in range(20_000)])
    assert (dv[:, 0] / T).std() == pytest.approx(1.86e-3 / math.sqrt(T), rel=0.05)
    b0 = np.array([imu(ImuParams(gyro_turn_on_bias=0.0087, accel_turn_on_bias=0.02), seed=k).bg
                   for k in range(400)])
    assert b0.std() == pytest.approx(0.0087, rel=0.15)
    scaled = imu(ImuParams(accel_scale=(0.0, 0.0, 0.01)))
    assert scaled.period(still(scaled)).accel[2] == pytest.approx(-G0 * 1.01)
    tilted = imu(ImuParams(misalign_deg=(0.0, 1.0, 0.0)))  # axes pitched up: as a nose-up vehicle, +x
    assert tilted.period(still(tilted)).accel[0] == pytest.approx(G0 * math.sin(math.radians(1.0)), rel=1e-6)
    w = World(AF, estimator="ekf", config=dataclasses.replace(
        MOD, sensors=SensorConfig(imu=ImuParams(accel_range=2.0 * G0))))
    X = list(w.X)
    X[4], X[5] = 0.002, -3.0  # falling at 3 m/s onto the ground: the touchdown shock clips
    w.X, w.landed = type(w.X).of(tuple(X)), False
    w.advance((0.0,) * 4)
    assert w.sensor_frame().imu.clipping[2] >= 1
    w.advance((0.0,) * 4)
    assert w.sensor_frame().imu.clipping == (0, 0, 0)  # resting: 1 g, within the range


def test_vibration_follows_the_rotor_speed():
    p = ImuParams(vibration_accel=0.5)
    def spread(speed):
        w = World(AF, estimator="ekf", config=dataclasses.replace(MOD, sensors=SensorConfig(imu=p)),
                  seed=1)
        X = list(w.X)
        X[4] = 50.0
        w.X, w.landed = type(w.X).of(tuple(X)), False
        acc = []
        for _ in range(100):
            w.advance((speed,) * 4, wind=(0.0, 0.0, 0.0))
            acc.append(w.sensor_frame().imu.accel[0])
        return np.std(acc)
    assert spread(AF.w_hover) > 3.0 * spread(0.5 * AF.w_hover) > 0.0


# --- barometer, GPS, magnetometer ----------------------------------------------------------------

def test_baro_is_isa_with_noise_drift_and_ground_effect():
    assert isa_altitude(isa_pressure(488.0)) == pytest.approx(488.0, abs=1e-9)
    assert isa_pressure(0.0) == 101325.0 and isa_pressure(488.0) == pytest.approx(95598.3, abs=1.0)
    b = Baro(BaroParams(noise=0.1), rng(1), 488.0, AF.w_hover, rng(2))
    alts = np.array([b.read(490.0, 2.0, (0.0,) * 4).alt for _ in range(5000)])
    assert alts.mean() == pytest.approx(490.0, abs=0.01) and alts.std() == pytest.approx(0.1, rel=0.05)
    drifts = []
    for k in range(300):  # a random walk: spread sqrt(walk^2 t) after t = 100 s (5000 readings)
        d = Baro(BaroParams(drift_walk=0.005), rng(k), 488.0, AF.w_hover, rng(0))
        for _ in range(5000):
            d.read(490.0, 2.0, (0.0,) * 4)
        drifts.append(d.drift)
    assert np.std(drifts) == pytest.approx(0.005 * math.sqrt(100.0), rel=0.15)
    ge = Baro(BaroParams(ground_effect_pa=5.0), rng(1), 488.0, AF.w_hover, rng(2))
    hover = (AF.w_hover,) * 4
    low, high = ge.read(488.2, 0.2, hover), ge.read(489.5, 1.5, hover)
    assert high.alt == pytest.approx(489.5, abs=1e-6)  # above 1 m: none
    assert low.pressure - isa_pressure(488.2) == pytest.approx(5.0 * 0.8)  # downwash raises it
    assert low.alt < 488.2 - 0.2 and ge.read(488.0, 0.0, (0.0,) * 4).alt == pytest.approx(488.0)  # rotors off


def test_gps_noise_correlation_rate_and_latency():
    p = GpsParams(noise_h=0.3, vel_noise_h=0.05)
    g = Gps(p, rng(4), HOME, rng(5))
    err = np.array([frames.geodetic_to_ned(HOME, s.lat, s.lon, s.alt) for s in
                    (g.read((10.0, -5.0, -3.0), (1.0, 0.0, 0.0)) for _ in range(4000))]) - (10.0, -5.0, -3.0)
    assert err[:, 0].std() == pytest.approx(0.3, rel=0.05) and abs(err[:, 2]).max() < 1e-6
    gm = Gps(GpsParams(drift_h=0.5, drift_tau=20.0), rng(6), HOME, rng(7))
    e = np.array([frames.geodetic_to_ned(HOME, s.lat, s.lon, s.alt)[1] for s in
                  (gm.read((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) for _ in range(40_000))])
    assert e.std() == pytest.approx(0.5, rel=0.2)
    assert np.corrcoef(e[:-10], e[10:])[0, 1] == pytest.approx(math.exp(-1.0 / 20.0), abs=0.03)  # 1 s lag
    # rate and latency through the world: a vehicle moving north at 2 m/s
    w = World(AF, estimator="ekf", seed=3)
    X = list(w.X)
    X[1], X[4] = 2.0, 10.0
    w.X, w.landed = type(w.X).of(tuple(X)), False
    fixes = []
    for k in range(500):  # 2 s
        f = w.sensor_frame()
        if f.gps is not None:
            n = frames.geodetic_to_ned(HOME, f.gps.lat, f.gps.lon, f.gps.alt)[0]
            fixes.append((w.t, n, w.X[0]))
            assert f.gps.fix == GPS_FIX_3D and f.gps.satellites == 10 and f.gps.eph == 0.5
        w.advance((AF.w_hover,) * 4, wind=(2.0, 0.0, 0.0))  # drifting with the air: no drag
    times = [t for t, _, _ in fixes]
    assert len(fixes) == 19 and times[0] == pytest.approx(0.112)  # 10 Hz, the first 110 ms late
    assert all(b - a == pytest.approx(0.1, abs=0.0041) for a, b in zip(times, times[1:]))
    for t, n, truth in fixes:  # each fix is where the vehicle was one latency (rounded to 4 ms) ago
        assert truth - n == pytest.approx(2.0 * (t - math.floor((t - 0.11 + 1e-9) * 10) / 10), abs=1e-6)


def test_magnetometer_points_along_declination_and_inclination_and_sees_the_motors():
    p = MagParams(declination_deg=3.2, inclination_deg=63.5, strength=0.48)
    m = Mag(p, rng(0), AF.w_hover, rng(1))
    X = [0.0] * 12
    for yaw_deg in (0.0, 30.0, -100.0):
        X[10] = math.radians(-yaw_deg)  # paper psi = -yaw
        b = m.read(tuple(X), (0.0,) * 4).field
        heading = -math.degrees(math.atan2(b[1], b[0])) + 3.2  # what an autopilot computes, level
        assert frames.wrap_pi(math.radians(heading - yaw_deg)) == pytest.approx(0.0, abs=1e-9)
        assert math.degrees(math.atan2(b[2], math.hypot(b[0], b[1]))) == pytest.approx(63.5)
        assert math.sqrt(sum(x * x for x in b)) == pytest.approx(0.48)
    mi = Mag(dataclasses.replace(p, motor_interference=(0.0, 0.0, 0.02)), rng(0), AF.w_hover, rng(1))
    off, hover = mi.read(tuple(X), (0.0,) * 4).field, mi.read(tuple(X), (AF.w_hover,) * 4).field
    assert hover[2] - off[2] == pytest.approx(0.02) and hover[0] == off[0]
    noisy = Mag(dataclasses.replace(p, noise=0.004), rng(2), AF.w_hover, rng(1))
    assert np.std([noisy.read(tuple(X), (0.0,) * 4).field[0] for _ in range(4000)]) == pytest.approx(0.004, rel=0.06)


def test_rates_of_the_frame_parts():
    w = World(AF, estimator="ekf", seed=1)
    counts = {"baro": 0, "mag": 0, "gps": 0}
    for _ in range(1000):  # 4 s
        f = w.sensor_frame()
        for k in counts:
            counts[k] += getattr(f, k) is not None
        w.advance((0.0,) * 4)
    assert counts == {"baro": 200, "mag": 400, "gps": 39}  # 50, 100 Hz; 10 Hz less the first 110 ms


# --- determinism and the truth path ------------------------------------------------------------

def _frames(seed: int, n: int = 300) -> list:
    w = World(AF, estimator="ekf", config=MOD, seed=seed)
    out = []
    for k in range(n):
        out.append(w.sensor_frame())
        w.advance((AF.w_hover * (1.05 + 0.01 * math.sin(k / 10.0)),) * 4)
    return out


def test_same_seed_same_samples_other_seed_others():
    a, b = _frames(7), _frames(7)
    assert repr(a) == repr(b)  # NaN-safe equality, to the bit
    assert _frames(8)[-1] != a[-1]


def test_the_truth_path_draws_as_before_and_the_plant_does_not_depend_on_the_estimator():
    t, e = World(AF, config=MOD, seed=4), World(AF, config=MOD, seed=4, estimator="ekf")
    assert t.suite is None
    noise_ss = np.random.SeedSequence(4).spawn(2)[0]  # the noise stream keeps its index
    first = np.random.default_rng(noise_ss).standard_normal((256, 12))[0] * MOD.noise.per_state()
    assert t.measure() == pytest.approx(tuple(np.array(t.X) + first), abs=0.0)
    for k in range(200):
        cmd = (AF.w_hover * 1.06, AF.w_hover * 1.05, AF.w_hover * 1.06, AF.w_hover * 1.07)
        t.advance(cmd)
        e.advance(cmd)
        e.sensor_frame()
        assert t.X == e.X and t.w == e.w and t.landed == e.landed
    delayed = dataclasses.replace(MOD, actuator_ms=5.0, sensing_ms=2.0)
    t, e = World(AF, config=delayed, seed=4), World(AF, config=delayed, seed=4, estimator="ekf")
    for k in range(50):
        t.advance((AF.w_hover * 1.06,) * 4)
        e.advance((AF.w_hover * 1.06,) * 4)
        assert t.X == e.X
    assert e.sensor_frame().imu.dvel[2] < 0.0


def test_world_file_sensor_sections_are_checked():
    with pytest.raises(worldconfig.WorldError, match=r"\[gps\].*rate"):
        worldconfig.from_mapping({"gps": {"rate": 0.0}})
    with pytest.raises(worldconfig.WorldError, match=r"\[imu\].*unknown key.*gyro_nois\b"):
        worldconfig.from_mapping({"imu": {"gyro_nois": 1.0}})
    with pytest.raises(worldconfig.WorldError, match=r"misalign_deg must be 3 numbers"):
        worldconfig.from_mapping({"imu": {"misalign_deg": [1.0, 2.0]}})
    c = worldconfig.from_mapping({"mag": {"declination_deg": -12.5}, "baro": {"noise": 0.3}})
    assert c.sensors.mag.declination_deg == -12.5 and c.sensors.baro.noise == 0.3
    assert MOD.sensors.imu.gyro_noise_density > 0 and worldconfig.load("calm").sensors.imu == ImuParams()
    with pytest.raises(ValueError, match="estimator"):
        World(AF, estimator="kalman")


def test_docs_name_every_sensor_parameter():
    from pathlib import Path

    from simulator import sensorparams
    from simulator.sensorsuite import SensorConfig
    text = (Path(__file__).resolve().parent.parent / "docs" / "sensors.md").read_text()
    for f in dataclasses.fields(SensorConfig):
        assert f"`[{f.name}]`" in text
        for key, default, unit, doc in sensorparams.table(type(f.default_factory())):
            assert f"| `{key}` | {unit} |" in text, key
