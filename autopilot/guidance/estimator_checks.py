"""The commander's checks of the estimate (``--estimator ekf``), as PX4's ``estimatorChecks``:

- **preflight** (:func:`preflight`): arming is refused until the estimator has converged
  (tilt and heading aligned, GPS aiding started) and while an innovation test ratio is
  above its ``COM_ARM_EKF_*`` limit (PX4's "Preflight Fail: EKF ... ERROR"); the reason
  goes into the refusal's STATUSTEXT and clears SYS_STATUS PREARM_CHECK;
- **position validity** (:class:`PositionValidity`): the horizontal position counts as lost
  (the position-loss failsafe's input, docs/failsafes.md) once the estimate has been unusable
  (``xy_valid`` false, or its accuracy worse than ``COM_POS_FS_EPH``) for ``COM_POS_FS_DELAY``
  seconds, and as regained after one second of usable estimates (PX4's probation).

Pure: sim time only through ``t``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.guidance.types import Rejected
from autopilot.params.spec import param

PROBATION = 1.0  # s of a usable estimate before the position counts as regained (PX4: 1 s)


@dataclass(frozen=True)
class EstimatorCheckSettings:
    """The commander's estimator parameters (PX4 names, meanings and defaults)."""

    pos_fs_delay: float = param(
        "COM_POS_FS_DELAY", 1, 1, 100, "s", "loss of position failsafe activation delay: the "
        "position checks must fail this long before the failsafe acts", integer=True, to_field=float)
    pos_fs_eph: float = param(
        "COM_POS_FS_EPH", 5.0, -1.0, 1000.0, "m", "horizontal position error (1 sigma) beyond "
        "which the position counts as lost (-1 = the estimator's valid flag alone)")
    arm_pos_ratio: float = param(
        "COM_ARM_EKF_POS", 0.5, 0.1, 1.0, "", "arming refused while the horizontal position "
        "innovation test ratio is above this")
    arm_vel_ratio: float = param(
        "COM_ARM_EKF_VEL", 0.5, 0.1, 1.0, "", "arming refused while the velocity innovation test "
        "ratio is above this")
    arm_hgt_ratio: float = param(
        "COM_ARM_EKF_HGT", 1.0, 0.1, 1.0, "", "arming refused while the height innovation test "
        "ratio is above this")
    arm_yaw_ratio: float = param(
        "COM_ARM_EKF_YAW", 0.5, 0.1, 1.0, "", "arming refused while the heading innovation test "
        "ratio is above this")


def preflight(est, settings: EstimatorCheckSettings) -> str | None:
    """Why arming must be refused with the estimate ``est`` (None: no estimate yet), or
    None when it may arm."""
    if est is None:
        return "estimator not initialised"
    if not est.converged:
        return "estimator not converged (tilt, heading and GPS aiding must be aligned)"
    for ratio, limit, what in ((est.pos_horiz_ratio, settings.arm_pos_ratio, "HORIZ POS"),
                               (est.vel_ratio, settings.arm_vel_ratio, "VEL"),
                               (est.pos_vert_ratio, settings.arm_hgt_ratio, "HGT"),
                               (est.mag_ratio, settings.arm_yaw_ratio, "YAW")):
        if not (math.isfinite(ratio) and ratio <= limit):
            return f"Preflight Fail: EKF {what} ERROR (test ratio {ratio:.2f} > {limit:g})"
    return None


def arming_refusal(cmd) -> str | None:
    """Why the estimate forbids arming the commander ``cmd`` now (the text after "Arming
    denied: "), or None: the estimator's refusal (:func:`preflight`, kept in
    ``cmd.arm_refusal``), or no valid position while the mode needs one (PX4's mode
    requirements). SYS_STATUS PREARM_CHECK reports the same."""
    if cmd.arm_refusal is not None:
        return cmd.arm_refusal
    if not cmd.pos_valid and cmd.task.uses_position(cmd):
        return f"{cmd.mode.px4_name} needs a valid position estimate"
    return None


def check_arming(cmd, force: bool) -> None:
    """Raise :class:`Rejected` with :func:`arming_refusal`'s reason; ``force`` (PX4's
    force-arm) skips the checks."""
    why = None if force else arming_refusal(cmd)
    if why is not None:
        raise Rejected(f"Arming denied: {why}")


class PositionValidity:
    """Whether the horizontal position may be flown on, with PX4's hysteresis in time:
    lost after failing for ``COM_POS_FS_DELAY``, regained after ``PROBATION`` passing.
    ``valid``: at start (the truth path's sample is valid; an estimator's position is not
    until it has passed for ``PROBATION``)."""

    def __init__(self, valid: bool = True) -> None:
        self.initial = valid
        self.reset()

    def reset(self) -> None:
        self.valid = self.initial
        self._fail_since: float | None = None
        self._pass_since: float | None = None

    def update(self, t: float, xy_valid: bool, eph: float, settings: EstimatorCheckSettings) -> bool:
        """The estimate at sim time ``t``: its ``xy_valid`` flag and horizontal accuracy
        ``eph`` [m, 1 sigma]; returns whether the position counts as valid now."""
        limit = settings.pos_fs_eph
        ok = bool(xy_valid) and (limit < 0 or (math.isfinite(eph) and eph <= limit))
        if ok:
            self._fail_since = None
            if self._pass_since is None:
                self._pass_since = t
            if not self.valid and t - self._pass_since >= PROBATION:
                self.valid = True
        else:
            self._pass_since = None
            if self._fail_since is None:
                self._fail_since = t
            if self.valid and t - self._fail_since >= settings.pos_fs_delay:
                self.valid = False
        return self.valid
