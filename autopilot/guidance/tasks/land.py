"""AUTO.LAND: descend at MPC_LAND_SPEED where the vehicle is; the commander disarms
COM_DISARM_LAND after touchdown. Without a horizontal position it descends level on the
altitude loop alone (PX4's Descend, reported as AUTO.LAND). :class:`Descent` is the descent
RTL and a mission's NAV_LAND fly too."""

from __future__ import annotations

from autopilot.guidance.modes import Mode
from autopilot.guidance.tasks.base import Task
from autopilot.guidance.types import Guidance, Motors, Rejected


class Descent:
    """A landing descent at ``xy``: the altitude reference sinks at MPC_LAND_SPEED, never
    more than 1 m below the vehicle."""

    def __init__(self, xy: tuple, z: float) -> None:
        self.xy, self.z = xy, z

    def step(self, ctx, dt: float, yaw: float, level: bool = False) -> Guidance:
        if ctx.landed:
            return Guidance(ctx.pos, yaw, Motors.IDLE)
        speed = ctx.settings.land_speed
        self.z = max(self.z - speed * dt, ctx.pos[2] - 1.0)
        if level and not ctx.pos_valid:  # no position: level, the altitude loop alone
            return Guidance(ctx.pos, yaw, Motors.FLY, att=(0.0, 0.0, yaw), rates=(0.0, 0.0, 0.0),
                            z_ref=(self.z, -speed, 0.0))
        return Guidance((self.xy[0], self.xy[1], self.z), yaw, Motors.FLY)


class Land(Task):
    mode = Mode.LAND
    enter_without_position = True

    def __init__(self) -> None:
        self.descent = Descent((0.0, 0.0), 0.0)
        self.yaw = 0.0
        self.level = False  # descending without position (PX4's Descend)

    def can_command(self, ctx) -> None:
        """NAV_LAND's precondition."""
        if not ctx.armed:
            raise Rejected("Land denied: not armed")

    def enter(self, ctx) -> None:
        self.level = False
        self.descent = Descent((ctx.pos[0], ctx.pos[1]), ctx.pos[2])
        self.yaw = ctx.psi

    def face(self, psi: float) -> None:
        self.yaw = psi

    def uses_position(self, ctx) -> bool:
        return not self.level

    def step(self, ctx, dt: float) -> Guidance:
        return self.descent.step(ctx, dt, self.yaw, self.level)
