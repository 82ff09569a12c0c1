"""OFFBOARD: fly the external setpoint stream (:class:`~autopilot.guidance.offboard.Offboard`
holds what arrived); entered only while setpoints stream, as PX4."""

from __future__ import annotations

from autopilot.guidance.modes import Mode
from autopilot.guidance.tasks.base import Task
from autopilot.guidance.types import Guidance, Motors, Rejected


class OffboardTask(Task):
    mode = Mode.OFFBOARD
    enter_without_position = True  # attitude setpoints need none

    def can_enter(self, ctx) -> None:
        super().can_enter(ctx)
        if not ctx.offboard_alive(ctx.wall):
            raise Rejected("Switching to OFFBOARD denied: no setpoint stream")

    def enter(self, ctx) -> None:
        ctx.offboard.enter(ctx.pos, ctx.state.vel, ctx.psi, ctx.state.att)

    def uses_position(self, ctx) -> bool:
        return not ctx.offboard.attitude_mode

    def step(self, ctx, dt: float) -> Guidance:
        s, off = ctx.settings, ctx.offboard
        if off.attitude_mode:
            att, ff, thrust = off.fly_attitude(dt, ctx.hover_thrust)
            return Guidance(ctx.pos, att[2], Motors.FLY, att=att, rates=ff, thrust=thrust)
        pos, yaw, vel, acc = off.fly(ctx.t, dt, s.xy_vel_max, s.offboard_z_speed)
        return Guidance(pos, yaw, Motors.FLY, vel=vel, acc=acc)
