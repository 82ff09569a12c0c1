"""What a flight task is: one mode's preconditions, its entry and its step.

The model is PX4's navigator modes and flight tasks: the commander arms, arbitrates and runs
the current task; a task keeps its own state (where it holds, which phase it is in) and
reads the vehicle through ``ctx``, the :class:`~autopilot.guidance.commander.Commander`
(``ctx.pos``, ``ctx.psi``, ``ctx.state``, ``ctx.home``, ``ctx.landed``, ``ctx.armed``,
``ctx.t``, ``ctx.wall``, ``ctx.settings``, ``ctx.nav``, ``ctx.offboard``...). A task changes
the mode only through ``ctx.switch(mode, text)`` and reports through ``ctx.event(text)``.
"""

from __future__ import annotations

import math

from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import ROI_NEXT_WAYPOINT
from autopilot.guidance.types import Guidance, Motors, NotNow


class Task:
    """A mode's behaviour. Subclasses set :attr:`mode` and override what they need."""

    mode: Mode
    enter_without_position = False  # may be entered while the horizontal position is lost

    def can_enter(self, ctx) -> None:
        """Refuse (raise :class:`~autopilot.guidance.types.Rejected`) a request for this mode
        that cannot be flown now; the default: it needs a horizontal position."""
        if not ctx.pos_valid and not self.enter_without_position:
            raise NotNow(f"Switching to {self.mode.px4_name} denied: no position")

    def requested(self, ctx) -> None:
        """The ground asked for this mode (not a failsafe, not a command of its own)."""

    def enter(self, ctx) -> None:
        """Becoming the current task: capture targets from where the vehicle is now."""

    def leave(self, ctx) -> None:
        """Another task takes over (or the vehicle disarms)."""

    def uses_position(self, ctx) -> bool:
        """Flying it now needs the horizontal position (lost: the position failsafe acts)."""
        return True

    def face(self, psi: float) -> None:
        """Hold the heading ``psi`` from now on (a region of interest was cleared)."""

    def step(self, ctx, dt: float) -> Guidance:
        """What to fly this control period [dt s of sim time]."""
        return Guidance(ctx.pos, ctx.psi, Motors.FLY)


def cruise(ctx, want: float | None) -> float:
    """Horizontal reference speed cap: ``want`` (or MPC_XY_CRUISE), never above MPC_XY_VEL_MAX."""
    s = ctx.settings
    return min(s.xy_vel_max, want if want and want > 0 else s.cruise_speed)


def roi_yaw(ctx, yaw: float | None, held: float, next_wp: tuple | None = None) -> float | None:
    """The heading that faces the region of interest (missions and hold), else ``yaw``;
    ``held``: the task's held heading, kept when the vehicle is on the point it would face."""
    roi = ctx.nav.roi
    if roi is None:
        return yaw
    if roi[0] == ROI_NEXT_WAYPOINT:
        if next_wp is None:
            return yaw
        target, offset = next_wp, roi[1]
    else:
        target, offset = roi, 0.0
    dx, dy = target[0] - ctx.pos[0], target[1] - ctx.pos[1]
    if math.hypot(dx, dy) < 0.5:
        return yaw if yaw is not None else held
    return math.remainder(math.atan2(dy, dx) + offset, 2 * math.pi)
