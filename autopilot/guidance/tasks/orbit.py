"""ORBIT (PX4's POSCTL sub mode): circle a centre, started and changed by MAV_CMD_DO_ORBIT
(:class:`~autopilot.guidance.orbit.Orbit` flies the circle)."""

from __future__ import annotations

from autopilot.guidance.modes import Mode
from autopilot.guidance.orbit import YAW_UNCHANGED, Orbit
from autopilot.guidance.tasks.base import Task
from autopilot.guidance.types import Guidance, Motors, Rejected


class OrbitTask(Task):
    mode = Mode.ORBIT

    def __init__(self) -> None:
        self.orbit: Orbit | None = None  # the orbit flown (the last one, after leaving)

    def can_enter(self, ctx) -> None:
        if ctx.mode is not Mode.ORBIT:
            raise Rejected("Mode ORBIT denied: start an orbit with MAV_CMD_DO_ORBIT")
        super().can_enter(ctx)

    def command(self, ctx, centre: tuple | None, z: float | None, radius: float | None,
                speed: float | None, yaw_mode: int | None) -> None:
        """MAV_CMD_DO_ORBIT: circle ``centre`` (x, y NWU) at altitude ``z`` (NWU), ``radius``
        [m] (> 0 clockwise) and tangential ``speed`` [m/s]; None keeps the current orbit's
        value (or PX4's defaults: here, 1 m, 1 m/s, MC_ORBIT_YAW_MOD). A radius outside
        1..MC_ORBIT_RAD_MAX is refused (PX4 accepts it and then fails in the air)."""
        if radius is not None and abs(radius) < 1.0:
            raise Rejected(f"Orbit denied: radius {radius:g} m below 1 m")
        if not ctx.armed or ctx.landed:
            raise Rejected("Orbit denied: not flying")
        old = self.orbit if ctx.mode is Mode.ORBIT else None
        if radius is None:
            radius = old.signed_radius if old else 1.0
        if speed is None:
            speed = old.speed if old else 1.0
        rad_max = ctx.settings.orbit_rad_max
        if not 1.0 <= abs(radius) <= rad_max:
            raise Rejected(f"Orbit denied: radius {abs(radius):g} m outside 1..{rad_max:g} m")
        if not 0.0 < abs(speed) <= 50.0:
            raise Rejected(f"Orbit denied: velocity {speed:g} m/s")
        if yaw_mode is None or yaw_mode == YAW_UNCHANGED:
            yaw_mode = old.yaw_mode if old else ctx.settings.orbit_yaw_mode
        if not 0 <= yaw_mode <= 4:
            raise Rejected(f"Orbit denied: yaw behaviour {yaw_mode} unknown")
        if centre is None:
            centre = old.centre if old else (ctx.pos[0], ctx.pos[1])
        if z is None:
            z = old.z if old else ctx.pos[2]
        if ctx.home is not None and z < ctx.home[2] + 0.5:
            raise Rejected("Orbit denied: altitude below home")
        ctx.check_target((centre[0], centre[1], z))
        self.orbit = Orbit.start(centre, z, radius, speed, yaw_mode, ctx.pos, ctx.psi)
        if ctx.mode is not Mode.ORBIT:
            ctx.switch(Mode.ORBIT, "Mode ORBIT")

    def step(self, ctx, dt: float) -> Guidance:
        o = self.orbit
        if o is None:
            return super().step(ctx, dt)
        tgt, vel, acc, yaw = o.step(ctx.pos, dt, ctx.settings.xy_vel_max, 2.0)
        return Guidance(tgt, yaw, Motors.FLY, vel=vel, acc=acc, yaw_rate=o.yaw_rate)
