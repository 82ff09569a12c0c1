"""What the autopilot estimated against truth, for the runs of a campaign on the EKF.

:class:`Log` is the in-process loop's ``observe`` hook: after each control step of the scenario
it keeps the EKF's estimate of that step (``stack.navigation.est``: position NED, attitude
quaternion), at the scenario time the flight's truth row of that step carries. :func:`errors`
sets them against the truth of the judged window (from t0 on), issue 20's estimator targets:

- ``est_h_rms``: RMS of the horizontal position error [m]; ``est_v_rms``: of the vertical [m];
- ``est_tilt_rms_deg``: RMS of the roll and pitch errors, per axis [deg]; ``est_yaw_rms_deg`` [deg];
- ``glitch_moved``: with a GPS glitch in the world, the largest horizontal error from the
  glitch's start to 3 s after its end [m] (a glitch the gate rejects leaves it at the
  estimator's ordinary error; one it accepts pulls the estimate by up to the glitch's size).

Pure (numbers from the flight and the log); NaN where there is nothing to measure.
"""

from __future__ import annotations

import math

import numpy as np

from sil_contract import frames

METRICS = ("est_h_rms", "est_v_rms", "est_tilt_rms_deg", "est_yaw_rms_deg", "glitch_moved")
AFTER_GLITCH_S = 3.0  # judged after the glitch's end [s]


class Log:
    """``observe(t, stack)``: the EKF's estimate per step of the scenario (t: scenario time)."""

    def __init__(self):
        self.rows: list[tuple] = []

    def __call__(self, t: float, stack) -> None:
        est = stack.navigation.est
        if est is not None:
            self.rows.append((t, *est.pos, *frames.quat_to_euler_ned(est.q)))


def _truth(X: np.ndarray) -> np.ndarray:
    """NED position and FRD Euler angles (roll, pitch, yaw) of the paper's states, (N, 6)."""
    return np.column_stack([X[:, 0], -X[:, 2], -X[:, 4], X[:, 6], -X[:, 8], -X[:, 10]])


def errors(t: np.ndarray, X: np.ndarray, t0: float, log: Log, glitch: tuple | None = None) -> dict:
    """The metrics above; ``t``, ``X``: the flight's times and true states; ``glitch``: (start,
    end) in scenario time, None without one."""
    out = {m: math.nan for m in METRICS}
    if not log.rows:
        return out
    e = np.array(log.rows, dtype=float)
    idx = np.searchsorted(t, e[:, 0] - 1e-9)
    keep = (idx < len(t)) & (e[:, 0] >= t0 - 1e-9)
    e, idx = e[keep], idx[keep]
    keep = np.abs(t[idx] - e[:, 0]) < 1e-6  # the truth row of the same step
    e, idx = e[keep], idx[keep]
    if not len(e):
        return out
    d = e[:, 1:] - _truth(X[idx])
    d[:, 3:] = (d[:, 3:] + math.pi) % (2 * math.pi) - math.pi  # angle differences in -pi..pi
    h2 = d[:, 0] ** 2 + d[:, 1] ** 2
    out.update(est_h_rms=float(np.sqrt(h2.mean())), est_v_rms=float(np.sqrt((d[:, 2] ** 2).mean())),
               est_tilt_rms_deg=float(np.degrees(np.sqrt((d[:, 3:5] ** 2).mean()))),
               est_yaw_rms_deg=float(np.degrees(np.sqrt((d[:, 5] ** 2).mean()))))
    if glitch is not None:
        m = (e[:, 0] >= glitch[0] - 1e-9) & (e[:, 0] <= glitch[1] + AFTER_GLITCH_S + 1e-9)
        if m.any():
            out["glitch_moved"] = float(np.sqrt(h2[m].max()))
    return out


def glitch_window(world: dict, epoch: float) -> tuple | None:
    """The GPS glitch of a run's world mapping as (start, end) in scenario time, or None."""
    g = world.get("gps", {})
    if not any(g.get(k, 0.0) for k in ("glitch_north", "glitch_east", "glitch_down")):
        return None
    start = g.get("glitch_time", 0.0) - epoch
    d = g.get("glitch_duration", 0.0)
    return (start, start + d if d > 0.0 else math.inf)
