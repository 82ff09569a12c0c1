"""The rotor-loss failsafe: a rotor found lost is flown down in the relaxed hover, whatever
the controller.

Each control step :meth:`RotorFailure.observe` gives the sample (state, rotor speeds) to
the detector (:mod:`autopilot.control.rotor_loss`) while the vehicle flies; the step it
fires it returns the failsafe's :class:`~autopilot.guidance.failsafe.Trigger` (LAND, with
the STATUSTEXT "Motor k failure: landing"), which :meth:`RotorFailure.report` hands to the
failsafe table (``Failsafes.pending``: decided with every other failsafe at the next step,
by precedence), and from then on :meth:`RotorFailure.fly`
replaces the controller's rotor speeds with the reduced-attitude law's
(:mod:`autopilot.control.relaxed_hover`): the controllers assume four rotors, none of them
can fly three. It stays engaged until the motors stop flying (landed and idle, disarmed,
terminated): the rotor does not come back in flight. Failsafe name: ``rotor loss``
(docs/failsafes.md). Pure: sim time only through ``dt``.
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.control.relaxed_hover import RelaxedHover
from autopilot.control.rotor_loss import RotorLossDetector
from autopilot.guidance.failsafe import Trigger
from autopilot.guidance.failsafe_params import Action
from autopilot.params.spec import param
from sil_contract.airframe import Airframe

NAME = "rotor loss"  # the failsafe's name (docs/failsafes.md)
# its row of the failsafe table (autopilot/guidance/failsafe.py CHECKS) is NAME: the
# trigger arrives by input and is decided with the others at the next step


@dataclass(frozen=True)
class RotorFailureSettings:
    enabled: int = param("SIL_RL_EN", 1, 0, 1, "", "rotor-loss failsafe: 0 off, 1 a rotor detected "
                         "lost is flown down in the relaxed hover (yaw given up) and the mode is "
                         "AUTO.LAND", integer=True)
    descent: float = param("SIL_RL_DESC_SPD", 0.7, 0.2, 3.0, "m/s",
                           "descent speed after a rotor loss")


class RotorFailure:
    """Detector and law of one vehicle (``airframe``: the controller's nominal model)."""

    def __init__(self, airframe: Airframe, settings: RotorFailureSettings | None = None):
        self.settings = settings or RotorFailureSettings()
        self.airframe = airframe
        self.detector = RotorLossDetector(airframe)
        self.law: RelaxedHover | None = None  # set while engaged

    @property
    def lost(self) -> int:
        """The rotor (1..4) flown without, 0 = none."""
        return self.law.lost if self.law is not None else 0

    def configure(self, settings: RotorFailureSettings | None = None, model: Airframe | None = None) -> None:
        """New parameter values; a new nominal model restarts the detector (never the law
        while it is engaged)."""
        if settings is not None:
            self.settings = settings
            if not settings.enabled:  # detection off; a law flying stays until the motors stop
                self.detector.reset()
        if model is not None and model != self.airframe:
            self.airframe = model
            self.detector = RotorLossDetector(model)

    def tuned(self, tuning) -> None:
        """A :class:`~autopilot.params.table.Tuning` put into effect (a ParamService listener)."""
        self.configure(tuning.rotor_failure, tuning.model)

    @staticmethod
    def report(failsafes, trigger: Trigger, rotor: int) -> None:
        """Hand ``trigger`` to the failsafe table (decided at the commander's next step) and
        latch the loss of ``rotor``: until disarmed only landing, or what outranks it, flies."""
        failsafes.pending.setdefault(NAME, []).append(trigger)
        failsafes.rotor_lost = rotor

    def reset(self) -> None:
        self.detector.reset()
        self.law = None

    def observe(self, X: tuple, w_meas: tuple, dt: float, flying: bool) -> Trigger | None:
        """One sample; ``flying``: the controller flies and the vehicle is off the ground.
        Returns the failsafe's trigger the step a rotor is found lost, else None."""
        if not self.settings.enabled:
            return None
        if not flying:
            if self.law is None:
                self.detector.reset()
            return None
        if self.law is not None:
            return None
        verdict = self.detector.update(X, w_meas, dt, True)
        if not verdict.lost:
            return None
        self.law = RelaxedHover(self.airframe, verdict.lost)
        return Trigger(Action.LAND, f"Motor {verdict.lost} failure: landing")

    def fly(self, X: tuple, w_meas: tuple) -> tuple:
        """The rotor speeds of the relaxed-hover descent (only while :attr:`lost`)."""
        return self.law.update(X, w_meas, -self.settings.descent).w
