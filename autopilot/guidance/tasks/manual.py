"""POSCTL, ALTCTL, STABILIZED: flown from the sticks (MANUAL_CONTROL,
:class:`~autopilot.guidance.manual.ManualFlight`); entered only while sticks are live (PX4's
mode requirements). Sticks lost in flight: centred, and the manual-control loss failsafe
decides what follows."""

from __future__ import annotations

from autopilot.guidance.manual import ManualFlight, Sticks
from autopilot.guidance.modes import Mode
from autopilot.guidance.tasks.base import Task
from autopilot.guidance.types import Guidance, Motors, NotNow


class _Manual(Task):
    def __init__(self) -> None:
        self.flight = ManualFlight()

    def can_enter(self, ctx) -> None:
        if not ctx.manual_alive(ctx.wall):
            raise NotNow(f"Switching to {self.mode.px4_name} denied: no manual control")
        super().can_enter(ctx)

    def enter(self, ctx) -> None:
        self.flight.reset(ctx.pos, ctx.psi)

    def step(self, ctx, dt: float) -> Guidance:
        ms = ctx.manual_settings
        sticks = ctx.sticks if not ctx.failsafes.manual_lost else Sticks()
        if ctx.landed and sticks.throttle <= ms.hold_dz:
            self.flight.reset(ctx.pos, ctx.psi)  # on the ground without throttle: nothing to fly yet
            return Guidance(ctx.pos, ctx.psi, Motors.IDLE)
        return self.fly(ctx, sticks, dt)


class Posctl(_Manual):
    mode = Mode.POSCTL

    def fly(self, ctx, sticks: Sticks, dt: float) -> Guidance:
        pos, vel, acc, yaw, rate = self.flight.posctl(sticks, ctx.manual_settings, dt, ctx.climb_limits,
                                                      ctx.settings.xy_vel_max)
        return Guidance(pos, yaw, Motors.FLY, vel=vel, acc=acc, yaw_rate=rate)


class Altctl(_Manual):
    mode = Mode.ALTCTL
    enter_without_position = True

    def uses_position(self, ctx) -> bool:
        return False

    def fly(self, ctx, sticks: Sticks, dt: float) -> Guidance:
        att, ff, z_ref = self.flight.altctl(sticks, ctx.manual_settings, dt, ctx.climb_limits)
        return Guidance(ctx.pos, att[2], Motors.FLY, att=att, rates=ff, z_ref=z_ref)


class Stabilized(_Manual):
    mode = Mode.STABILIZED
    enter_without_position = True

    def uses_position(self, ctx) -> bool:
        return False

    def fly(self, ctx, sticks: Sticks, dt: float) -> Guidance:
        att, ff, thrust = self.flight.stabilized(sticks, ctx.manual_settings, dt, ctx.hover_thrust)
        return Guidance(ctx.pos, att[2], Motors.FLY, att=att, rates=ff, thrust=thrust)
