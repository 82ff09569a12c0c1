"""The vehicle's sensors together: one :class:`~sil_contract.sensing.SensorFrame` per control period.

Composed by :class:`simulator.world.World` with ``--estimator ekf``: the IMU every period
(integrated over it from the plant's physics steps), the barometer, magnetometer and GPS
when one of their epochs fell in the period. Their random sources are new, independent
streams of the world's seed (``SeedSequence(seed)`` children 3..7; 0..2 are the truth path's
noise, the wind and the injected truth-path faults, unchanged), so the truth path draws what
it drew before and one sensor's parameters never change another's realisation. Pure.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sil_contract.sensing import SensorFrame
from simulator.baro import Baro, BaroParams
from simulator.gps import Gps, GpsParams
from simulator.imu import Imu, ImuParams
from simulator.mag import Mag, MagParams

SEED_CHILDREN = 8  # SeedSequence(seed).spawn(8): 3 imu, 4 baro, 5 gps, 6 mag, 7 sensor faults


@dataclass(frozen=True)
class SensorConfig:
    """The world file's [imu], [baro], [gps] and [mag] sections."""

    imu: ImuParams = field(default_factory=ImuParams)
    baro: BaroParams = field(default_factory=BaroParams)
    gps: GpsParams = field(default_factory=GpsParams)
    mag: MagParams = field(default_factory=MagParams)


class SensorSuite:
    def __init__(self, cfg: SensorConfig, seed: int, physics_dt: float, substeps: int, w_hover: float,
                 home: tuple):
        ss = np.random.SeedSequence(seed).spawn(SEED_CHILDREN)
        faults = [np.random.default_rng(s) for s in ss[7].spawn(5)]  # gyro, accel, baro, mag, gps
        rng = np.random.default_rng
        self.home = tuple(home)
        self.imu = Imu(cfg.imu, rng(ss[3]), physics_dt, substeps, w_hover, (faults[0], faults[1]))
        self.baro = Baro(cfg.baro, rng(ss[4]), self.home[2], w_hover, faults[2])
        self.mag = Mag(cfg.mag, rng(ss[6]), w_hover, faults[3])
        self.gps = Gps(cfg.gps, rng(ss[5]), self.home, faults[4])

    def frame(self, t: float, X: tuple, w: tuple, imu_truth: tuple) -> SensorFrame:
        """What the sensors deliver in the control period ending at ``t`` (truth ``X``, ``w``;
        ``imu_truth``: the period's sums from :func:`simulator.imu.advance_period_imu`)."""
        imu = self.imu.period(imu_truth)
        baro = self.baro.sample(t, self.home[2] + X[4], X[4], w)
        mag = self.mag.sample(t, X, w)
        gps = self.gps.sample(t, X)  # NWU -> NED there (sil_contract.frames.nwu_to_ned's diag(1, -1, -1))
        return SensorFrame(imu, baro, mag, gps)

    def inject(self, command) -> None:
        """The sensor part of a :class:`~sil_contract.bus.wire.FaultCommand`."""
        self.imu.gyro_fault.set(command.gyro)
        self.imu.accel_fault.set(command.accel)
        self.baro.fault.set(command.baro)
        self.mag.fault.set(command.mag)
        self.gps.fault.set(command.gps)
