"""AUTO.TAKEOFF: climb straight up to the takeoff altitude, then hold there (AUTO.LOITER),
as PX4. Requested while disarmed (QGC's order), the climb starts once armed, from where the
vehicle stands then."""

from __future__ import annotations

import math

from autopilot.guidance.modes import Mode
from autopilot.guidance.tasks.base import Task
from autopilot.guidance.types import Guidance, Motors, Rejected


class Takeoff(Task):
    mode = Mode.TAKEOFF

    def __init__(self) -> None:
        self.target: tuple | None = None  # where it climbs to, NWU [m]; None until armed
        self.rel: float | None = None  # the altitude asked for above home [m]; None: MIS_TAKEOFF_ALT
        self.yaw = 0.0

    def requested(self, ctx) -> None:
        self.rel = None  # the mode without a command: MIS_TAKEOFF_ALT

    def enter(self, ctx) -> None:
        self.yaw = ctx.psi
        if self.target is None or ctx.landed:
            self.target = None  # computed when armed, from where it stands then

    def face(self, psi: float) -> None:
        self.yaw = psi

    def command(self, ctx, alt_rel: float | None) -> None:
        """NAV_TAKEOFF: climb to ``alt_rel`` metres above home (None: MIS_TAKEOFF_ALT)."""
        alt = ctx.settings.takeoff_alt if alt_rel is None else alt_rel
        if not (math.isfinite(alt) and alt > 0.0):
            raise Rejected(f"Takeoff denied: altitude {alt} m is not above home")
        home_z = ctx.home[2] if ctx.home else 0.0
        self.target = (ctx.pos[0], ctx.pos[1], home_z + alt)
        self.rel = alt  # kept for a takeoff requested while disarmed (QGC, MAVProxy)
        if ctx.mode is not Mode.TAKEOFF:
            ctx.switch(Mode.TAKEOFF, "Mode AUTO.TAKEOFF", enter=False)
        self.yaw = ctx.psi

    def step(self, ctx, dt: float) -> Guidance:
        s = ctx.settings
        if self.target is None:
            home_z = ctx.home[2] if ctx.home else 0.0
            alt = s.takeoff_alt if self.rel is None else self.rel
            self.target = (ctx.pos[0], ctx.pos[1], home_z + alt)
        tgt = self.target
        if not ctx.landed and abs(ctx.pos[2] - tgt[2]) < s.takeoff_accept and abs(ctx.state.dz) < 0.2:
            ctx.switch(Mode.LOITER, "Takeoff complete: Mode AUTO.LOITER", enter=False)
            ctx.task.resume_at(tgt, self.yaw)
        return Guidance(tgt, self.yaw, Motors.FLY)
