"""AUTO.RTL: climb to RTL_RETURN_ALT above home (if lower), fly to home or the rally point
RTL_TYPE picks (:func:`destination`), land there."""

from __future__ import annotations

import math

from autopilot.guidance.modes import Mode
from autopilot.guidance.tasks.base import Task
from autopilot.guidance.tasks.land import Descent
from autopilot.guidance.types import Guidance, Motors, Rejected

CLIMB, RETURN, LAND = 0, 1, 2  # the phases


def destination(ctx) -> tuple:
    """Where RTL lands (x, y), as PX4's ``findRtlDestination`` (1.15): RTL_TYPE 0 the
    closest of home and the rally points, 1 the closest rally point (home if none);
    rally points within 10 m of home are ignored, and one must be closer by more than
    2 m than the best so far."""
    home = ctx.home or ctx.pos
    here = ctx.pos
    best, best_d = (home[0], home[1]), math.hypot(here[0] - home[0], here[1] - home[1])
    prefer_rally = ctx.settings.rtl_type == 1
    first = True
    for x, y in ctx.rally:
        if math.hypot(x - home[0], y - home[1]) < 10.0:
            continue
        d = math.hypot(here[0] - x, here[1] - y)
        if (prefer_rally and first) or d < best_d - 2.0:
            best, best_d, first = (x, y), d, False
    return best


class Rtl(Task):
    mode = Mode.RTL

    def __init__(self) -> None:
        self.phase = CLIMB
        self.yaw = 0.0
        self.start: tuple = (0.0, 0.0, 0.0)  # where it began, NWU [m]
        self.dest: tuple = (0.0, 0.0)  # x/y it returns to and lands at (home or a rally point)
        self.descent = Descent((0.0, 0.0), 0.0)

    def can_enter(self, ctx) -> None:
        super().can_enter(ctx)
        if ctx.home is None:
            raise Rejected("RTL denied: no home position")

    def can_command(self, ctx) -> None:
        """NAV_RETURN_TO_LAUNCH's precondition (the mode itself may be chosen on the ground)."""
        if not ctx.armed or ctx.landed:
            raise Rejected("RTL denied: not flying")

    def enter(self, ctx) -> None:
        self.phase, self.yaw = CLIMB, ctx.psi
        self.start = ctx.pos
        self.dest = destination(ctx)
        home = ctx.home or ctx.pos
        if self.dest != (home[0], home[1]):
            ctx.event("RTL: landing at rally point %.1f, %.1f" % self.dest)

    def face(self, psi: float) -> None:
        self.yaw = psi

    def step(self, ctx, dt: float) -> Guidance:
        s = ctx.settings
        home = ctx.home or ctx.pos
        ret_z = max(home[2] + s.rtl_alt, self.start[2])
        if self.phase == CLIMB:
            if abs(ctx.pos[2] - ret_z) < s.acceptance_radius:
                self.phase = RETURN
            return Guidance((self.start[0], self.start[1], ret_z), self.yaw, Motors.FLY)
        if self.phase == RETURN:
            tgt = (self.dest[0], self.dest[1], ret_z)
            if math.dist(ctx.pos, tgt) < s.acceptance_radius:
                self.phase = LAND
                self.descent = Descent(self.dest, ctx.pos[2])
            return Guidance(tgt, None, Motors.FLY)
        return self.descent.step(ctx, dt, self.yaw)
