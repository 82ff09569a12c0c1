"""The simulated world for one vehicle: plant state, clock, motors, ground, disturbances.

Pure (no I/O): the lockstep shell in ``simulator.process`` (or the lab's in-process loop)
feeds it rotor commands once per control period and publishes what it returns. Disturbances
come from a :class:`~simulator.worldconfig.WorldConfig`; their random sources are seeded from
``seed`` with independent streams (noise, turbulence), so switching one on does not change
the other's realisation. Per control period the order is fixed: :meth:`World.sense` (the
sample the autopilot gets), then :meth:`World.advance`.

One place per concern: rotor efficiency and failures (:mod:`simulator.faults`), actuator and
sensing delays (:mod:`simulator.latency`), sensor noise and bias on the state sample
(:mod:`simulator.sensors`), wind (:mod:`simulator.wind`), motor lag (:mod:`simulator.motors`),
the sensor models of ``--estimator ekf`` (:mod:`simulator.sensorsuite`: IMU, barometer,
magnetometer, GPS; docs/sensors.md); the world wires them around the plant and sets the start
(``config.start``: airborne at a position and attitude, rotors at the plant's hover speed).
Each is a no-op at its default, bit for bit.

Two estimators, two samples: with ``estimator="truth"`` (the paper's reproduction path) the
autopilot gets :meth:`World.sense`, the state with noise; with ``"ekf"`` it gets
:meth:`World.sensor_frame`, what the sensors measured during the period, and no state. The
plant steps the same either way (the IMU's kernel is the period kernel plus its sums), so the
truth trajectory does not depend on the choice for the same commands. ``config.sensing_ms``
delays the truth path's state only: the sensor models have their own latencies.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sil_contract.airframe import G, W_MAX, Airframe
from sil_contract.runconfig import CONTROL_RATE_HZ, DEFAULT_HOME, PHYSICS_RATE_HZ
from sil_contract.sensing import SensorFrame
from simulator.faults import RotorHealth, SensorFaults
from simulator.latency import ActuatorDelay, SensingDelay, steps
from simulator.motors import Motors
from sil_contract.state import REST, State
from simulator.plant import NEVER, Friction, advance_period, clamp_rotors, ground, rk4
from simulator.imu import advance_period_imu, imu_step_truth
from simulator.sensors import Sensors
from simulator.sensorsuite import SensorSuite
from simulator.wind import Wind
from simulator.worldconfig import WorldConfig


@dataclass
class World:
    """Plant + clock. ``physics_rate`` RK4 steps per second, ``substeps`` per control period."""

    airframe: Airframe
    physics_rate: float = PHYSICS_RATE_HZ  # RK4 steps per sim second [Hz]
    control_rate: float = CONTROL_RATE_HZ  # state samples (and actuator answers) per sim second [Hz]
    friction: Friction = Friction.QUADRATIC
    X: State = REST  # paper state, eq. 15 (starts resting on the ground at the origin)
    w: tuple = (0.0, 0.0, 0.0, 0.0)  # rotor speeds acting now [rad/s]
    landed: bool = True  # ground contact
    step_count: int = 0  # physics steps since start
    config: WorldConfig = field(default_factory=WorldConfig)  # disturbances (default: none)
    seed: int = 0  # seed of the world's random sources
    estimator: str = "truth"  # what the autopilot flies on: "truth" (sense) or "ekf" (sensor_frame)
    home: tuple = DEFAULT_HOME  # geodetic position of the NED origin (lat deg, lon deg, alt m AMSL)
    substeps: int = field(init=False)  # physics steps per control period

    def __post_init__(self) -> None:
        ratio = self.physics_rate / self.control_rate
        self.substeps = round(ratio)
        if self.substeps < 1 or abs(ratio - self.substeps) > 1e-9:
            raise ValueError(f"physics rate {self.physics_rate:g} Hz must be a whole multiple "
                             f"of the control rate {self.control_rate:g} Hz")
        self.dt = 1.0 / self.physics_rate
        c = self.config
        noise_ss, wind_ss = np.random.SeedSequence(self.seed).spawn(2)
        self.sensors = Sensors(c.noise, np.random.default_rng(noise_ss), c.sensor_bias)
        self.wind = Wind(c.wind_mean, c.w20, c.turbulence_altitude, c.gust,
                         1.0 / self.control_rate, np.random.default_rng(wind_ss))
        self.motors = Motors(c.tau_m, self.dt)
        self.air = (0.0, 0.0, 0.0)  # air velocity during the last period, NWU [m/s]
        if c.start is not None:
            (x, y, z), (phi, theta, psi) = c.start.pos, c.start.att
            self.X = State.of((x, 0.0, y, 0.0, z, 0.0, phi, 0.0, theta, 0.0, psi, 0.0))
            if c.start.airborne:
                self.w = (self.airframe.w_hover,) * 4
                self.landed = False
        self.rotors = RotorHealth(c.rotor_efficiency, c.fault, self.dt)
        self.injected = SensorFaults(np.random.default_rng(np.random.SeedSequence(self.seed).spawn(3)[2]))
        self.pos_valid = True  # the last sample's horizontal position was measured
        n_a, n_s = steps(c.actuator_ms, self.physics_rate), steps(c.sensing_ms, self.physics_rate)
        self.actuator = ActuatorDelay(n_a, self.w) if n_a else None
        self.sensing = SensingDelay(n_s, (self.X, self.w, self.landed)) if n_s else None
        if self.estimator not in ("truth", "ekf"):
            raise ValueError(f"estimator must be truth or ekf, got {self.estimator!r}")
        self.suite = None  # the sensor models (ekf only: the truth path draws nothing new)
        if self.estimator == "ekf":
            self.suite = SensorSuite(c.sensors, self.seed, self.dt, self.substeps, self.airframe.w_hover,
                                     self.home)
            self.imu = self.suite.imu
            self.imu_truth = self.imu.rest_truth(tuple(self.X), self.airframe.vector[G])

    @property
    def t(self) -> float:
        """Sim time [s], exact multiple of the physics step (no accumulated rounding)."""
        return self.step_count * self.dt

    def clamp_rotors(self, w_cmd: tuple) -> tuple:
        """The motors' physical range: 0 (stopped) .. w_max. The autopilot owns idle speed."""
        return clamp_rotors(tuple(w_cmd), self.airframe.vector[W_MAX])

    def measure(self) -> State:
        """The state as the autopilot's sample carries it: truth plus sensor noise."""
        return self.sense()[0]

    def sense(self) -> tuple[State, tuple, bool]:
        """What the autopilot's sample carries: (state with noise and bias, rotor speeds,
        ground contact), as they were ``config.sensing_ms`` ago (now without a delay), with
        the injected sensor faults (:attr:`pos_valid` says whether the position is measured)."""
        if self.sensing is None:
            X, w, landed = self.sensors.measure(self.X), self.w, self.landed
        else:
            X, w, landed = self.sensing.oldest()
            X = self.sensors.measure(X)
        if self.injected.active:
            X, self.pos_valid = self.injected.measure(X)
        else:
            self.pos_valid = True
        return X, w, landed

    def sensor_frame(self) -> SensorFrame:
        """What the sensors measured during the period that ended now (``estimator="ekf"``):
        the IMU over the last :meth:`advance` (at the start: a still period), the barometer,
        magnetometer and GPS when they have a new reading (docs/sensors.md)."""
        return self.suite.frame(self.t, self.X, self.w, self.imu_truth)

    def inject(self, command) -> None:
        """A :class:`~sil_contract.bus.wire.FaultCommand` from the autopilot (MAV_CMD_INJECT_FAILURE)."""
        self.rotors.inject(command.motors)
        self.injected.apply(command)
        if self.suite is not None:
            self.suite.inject(command)

    def advance(self, w_cmd: tuple, wind: tuple | None = None) -> None:
        """Integrate one control period with ``w_cmd`` held (zero-order hold).

        ``wind`` (NWU [m/s]) overrides the world's wind model for this period.
        """
        if wind is None:
            wind = self.wind.sample(self.t)
        self.air = wind
        P, q, rotors = self.airframe.vector, self.friction is Friction.QUADRATIC, self.rotors
        imu = self.suite is not None
        if imu and self.actuator is None and self.sensing is None:  # the same, with the IMU's sums
            X, w, self.landed, self.imu.phase, *truth = advance_period_imu(
                tuple(self.X), tuple(self.w), self.landed, tuple(w_cmd), self.step_count, self.substeps,
                self.dt, self.motors.k, P, q, tuple(wind), rotors.base, rotors.faulted,
                NEVER if rotors.onset is None else rotors.onset, rotors.injected, rotors.stuck,
                self.imu.phase, self.imu.vib)
            self.imu_truth = tuple(truth)
        elif self.actuator is None and self.sensing is None:  # one compiled call per period
            X, w, self.landed = advance_period(
                tuple(self.X), tuple(self.w), self.landed, tuple(w_cmd), self.step_count, self.substeps,
                self.dt, self.motors.k, P, q, tuple(wind), rotors.base, rotors.faulted,
                NEVER if rotors.onset is None else rotors.onset, rotors.injected, rotors.stuck)
        else:  # with delays: the same kernels, step by step around the delay lines
            cmd = self.clamp_rotors(w_cmd)
            X, w, landed, dt, wind = tuple(self.X), self.w, self.landed, self.dt, tuple(wind)
            n0, act, sense, motors = self.step_count, self.actuator, self.sensing, self.motors
            if act is not None:
                act.push(n0, cmd)
            stuck = rotors.stuck if any(rotors.stuck) else None
            sums, clip = [0.0] * 6, [0.0] * 3
            gyro = accel = (0.0, 0.0, 0.0)
            for n in range(n0, n0 + self.substeps):
                k = rotors.at(n)
                w_new = motors.step(w, cmd if act is None else act.at(n))
                w = w_new if stuck is None else tuple(a if s else b for a, b, s in zip(w, w_new, stuck))
                X0 = X
                X, landed = ground(rk4(X, w, dt, P, q, wind, k), w, P, k)
                if sense is not None:
                    sense.record((X, w, landed))
                if imu:
                    self.imu.phase, gyro, accel = imu_step_truth(X0, X, w, self.imu.phase, self.imu.vib, dt, P[G])
                    sums = [a + b * dt for a, b in zip(sums, gyro + accel)]
                    clip = [c + (1.0 if abs(a) >= self.imu.vib[3] else 0.0) for c, a in zip(clip, accel)]
            self.landed = landed
            if imu:
                self.imu_truth = (tuple(sums[:3]), tuple(sums[3:]), gyro, accel, tuple(clip))
        self.X, self.w = State.of(X), w
        self.step_count += self.substeps
