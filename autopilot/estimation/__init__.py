"""The autopilot's estimator: an error-state EKF on the sensor samples (docs/estimator.md).

    ekf = Ekf(EkfSettings(), home)      # home = (lat deg, lon deg, alt m AMSL): the NED origin
    est = ekf.step(t, frame)            # one control period (sil_contract.sensing.SensorFrame)
    X = paper_state(est)                # what the controllers fly on
"""

from autopilot.estimation.estimate import Estimate, paper_state
from autopilot.estimation.settings import EkfSettings

__all__ = ["Ekf", "EkfSettings", "Estimate", "paper_state"]


def __getattr__(name: str):
    """``Ekf`` on first use: its compiled kernels take ~0.15 s to load, which a process on the
    truth path (the lab, the campaigns, the test plugin's stacks) never needs."""
    if name == "Ekf":
        from autopilot.estimation.ekf import Ekf

        return Ekf
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
