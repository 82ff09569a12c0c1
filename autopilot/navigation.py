"""What the controllers fly on, per state sample: the chain in front of the commander.

Two paths (``--estimator``):

- ``truth``: the sample's state (the simulator's truth plus the world's noise: the paper's
  reproduction path) and its ``pos_valid`` flag (an injected GPS loss), judged by the same
  position check as the EKF's (lost ``COM_POS_FS_DELAY`` after the flag drops);
- ``ekf``: the sample carries no state, only what the sensors measured (its
  :class:`~sil_contract.sensing.SensorFrame`); :meth:`Ekf.step <autopilot.estimation.Ekf.step>`
  fuses it and :func:`~autopilot.estimation.paper_state` turns the estimate into the paper's
  12-state. The position counts as valid per the commander's estimator checks
  (:class:`~autopilot.guidance.estimator_checks.PositionValidity`: ``xy_valid`` and
  ``COM_POS_FS_EPH``, after ``COM_POS_FS_DELAY``), and arming waits for convergence
  (:func:`~autopilot.guidance.estimator_checks.preflight`).

On both paths the state filter (:class:`~autopilot.control.estimator.StateFilter`) runs
last: the EKF estimates the vehicle's state and its sensors' biases, not the external forces
(wind drag, model error) whose estimate the controllers cancel, which is what the filter's
acceleration-bias state adds; it also keeps the truth path exactly as it flew before.
Pure: sim time only through the sample.
"""

from __future__ import annotations

import math

from autopilot.control.estimator import StateFilter
from autopilot.estimation import EkfSettings, paper_state
from autopilot.guidance.estimator_checks import EstimatorCheckSettings, PositionValidity, preflight
from autopilot.sensor_status import SensorStatus
from sil_contract.airframe import Airframe
from sil_contract.runconfig import DEFAULT_HOME
from sil_contract.state import REST, State

ESTIMATORS = ("ekf", "truth")


def _ekf(settings: EkfSettings, home: tuple):
    from autopilot.estimation import Ekf  # loaded for the EKF path only (autopilot.estimation)

    return Ekf(settings, home)


class Navigation:
    """The estimator chain of one vehicle (see the module docstring)."""

    def __init__(self, airframe: Airframe, estimator: str = "truth", home: tuple = DEFAULT_HOME,
                 settings: EkfSettings | None = None, checks: EstimatorCheckSettings | None = None):
        if estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {', '.join(ESTIMATORS)}, not {estimator!r}")
        self.estimator = estimator
        self.filter = StateFilter(airframe)  # last in the chain: noise, and the disturbance estimate
        self.home = tuple(home)
        self.checks = checks or EstimatorCheckSettings()
        self.ekf = _ekf(settings or EkfSettings(), self.home) if estimator == "ekf" else None
        self.sensors = SensorStatus()  # the last readings and vibration metrics (telemetry)
        self.position = PositionValidity(valid=self.ekf is None)  # the EKF's: valid once it has passed 1 s
        self.est = None  # the EKF's last Estimate
        self.pos_valid = self.position.valid  # the horizontal position may be flown on
        self.arm_refusal: str | None = None if estimator == "truth" else preflight(None, self.checks)
        self.mismatch: str | None = None  # the samples do not carry what this path needs: why
        self.last: State = REST  # the last state handed on

    @property
    def disturbance(self) -> tuple:
        """The acceleration the controllers cancel (the state filter's) [m/s^2]."""
        return self.filter.disturbance

    def tuned(self, tuning) -> None:
        """New parameter values (a ParamService listener): the estimator checks and the EKF's
        settings, in effect from the next sample."""
        self.checks = tuning.estimator_checks
        if self.ekf is not None:
            self.ekf.settings = tuning.ekf  # the EKF reads its settings at every step

    def reset(self) -> None:
        """A new world (the simulator restarted): everything estimated is forgotten."""
        if self.ekf is not None:
            self.ekf.reset()
        self.sensors.reset()
        self.position.reset()
        self.est = None
        self.filter.E = None
        self.pos_valid = self.position.valid
        self.arm_refusal = None if self.ekf is None else preflight(None, self.checks)
        self.mismatch = None
        self.last = REST

    def step(self, sample, dt: float) -> State:
        """The state the commander and the controllers get for ``sample``
        (:class:`~sil_contract.bus.wire.StateSample`). A sample without what this path needs
        (a simulator started with the other ``--estimator``) keeps the last state and refuses
        arming with the reason (:attr:`mismatch`)."""
        if self.ekf is None:
            if not sample.has_state:
                return self._mismatch("the simulator sends no state (it runs --estimator ekf)")
            # the sample's flag (an injected GPS loss), with the same COM_POS_FS_DELAY hysteresis
            self.pos_valid = self.position.update(sample.t, sample.pos_valid, 0.0, self.checks)
            self.mismatch = self.arm_refusal = None
            X = self.last = self.filter.update(sample.x, sample.w, dt, sample.landed)
            return X
        frame = sample.sensors
        if frame is None:
            return self._mismatch("the simulator sends no sensor data (it runs --estimator truth)")
        self.mismatch = None
        self.sensors.update(sample.t, frame)
        est = self.est = self.ekf.step(sample.t, frame)
        self.arm_refusal = preflight(est, self.checks)
        eph = est.pos_horiz_accuracy
        self.pos_valid = self.position.update(sample.t, est.xy_valid, eph if math.isfinite(eph) else math.inf,
                                              self.checks)
        X = self.last = self.filter.update(paper_state(est), sample.w, dt, sample.landed)
        return X

    def _mismatch(self, why: str) -> State:
        self.mismatch = self.arm_refusal = why
        self.pos_valid = False
        return self.last
