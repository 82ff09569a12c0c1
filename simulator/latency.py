"""Actuator and sensing delays, in whole physics steps (1 ms at the default 1 kHz).

- :class:`ActuatorDelay`: the answer to the sample of period k (taken at physics step
  n_k = k * substeps) reaches the motors at step n_k + delay. At each physics step the
  newest command that is due acts; before the first one is due the initial command holds.
  A delay of 0 is today's loop exactly (the command acts from the step after its sample).
- :class:`SensingDelay`: the sample at step n carries the plant as it was at step
  n - delay (state, rotor speeds, ground contact), or the initial one while the run is
  younger than the delay. Sensor noise and bias are added to that delayed truth.

Whole steps, not whole control periods: periods would allow only 0, 4, 8, ... ms, too
coarse to find where a controller stops coping, and steps need no splitting of RK4.
"""

from __future__ import annotations

import math
from collections import deque


def steps(ms: float, physics_rate: float) -> int:
    """A delay in milliseconds as whole physics steps (rounded to the nearest)."""
    if not (math.isfinite(ms) and ms >= 0.0):
        raise ValueError(f"latency must be >= 0 ms, got {ms!r}")
    return int(round(ms * physics_rate / 1000.0))


class ActuatorDelay:
    """FIFO of (due step, command): what the motors are commanded at each physics step."""

    def __init__(self, delay_steps: int, initial: tuple):
        self.delay = int(delay_steps)
        self.active = tuple(initial)
        self._queue: deque = deque()

    def push(self, step: int, cmd: tuple) -> None:
        """The answer to the sample taken at physics step ``step``."""
        self._queue.append((step + self.delay, cmd))

    def at(self, step: int) -> tuple:
        """The command acting during physics step ``step`` (steps come in increasing order)."""
        q = self._queue
        while q and q[0][0] <= step:
            self.active = q.popleft()[1]
        return self.active


class SensingDelay:
    """The last ``delay + 1`` physics-step snapshots; :meth:`oldest` is the delayed one."""

    def __init__(self, delay_steps: int, snapshot: tuple):
        self.delay = int(delay_steps)
        self._ring: deque = deque([snapshot], maxlen=self.delay + 1)

    def record(self, snapshot: tuple) -> None:
        """The plant after one more physics step."""
        self._ring.append(snapshot)

    def oldest(self) -> tuple:
        """The snapshot ``delay`` steps ago (the first one while fewer were recorded)."""
        return self._ring[0]
