"""AUTO.MISSION: the uploaded mission, flown by the
:class:`~autopilot.guidance.navigator.Navigator`; arming in AUTO.MISSION starts it (QGC's
order), on the ground it takes off first. A NAV_LAND item descends as AUTO.LAND does, a
NAV_RETURN_TO_LAUNCH item hands over to AUTO.RTL."""

from __future__ import annotations

from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import MissionState, NavContext
from autopilot.guidance.tasks.base import Task, cruise, roi_yaw
from autopilot.guidance.tasks.land import Descent
from autopilot.guidance.types import Guidance, Motors, Rejected


class Mission(Task):
    mode = Mode.MISSION

    def __init__(self) -> None:
        self.landing = False  # the mission's NAV_LAND is descending
        self.yaw = 0.0  # the heading held where the mission gives none
        self.descent = Descent((0.0, 0.0), 0.0)

    def can_enter(self, ctx) -> None:
        super().can_enter(ctx)
        if not ctx.nav.items:
            raise Rejected("AUTO.MISSION denied: no mission uploaded")

    def check_start(self, ctx, first: int | None) -> None:
        """MISSION_START's preconditions: a mission, and the item to start from in it."""
        n = len(ctx.nav.items)
        if not n:
            raise Rejected("Mission start denied: no mission")
        if first is not None and first >= n:
            raise Rejected(f"Mission start denied: no item {first}")

    def enter(self, ctx) -> None:
        self.landing = False
        self.yaw = ctx.psi
        if ctx.armed:
            ctx.nav.start()

    def leave(self, ctx) -> None:
        ctx.nav.pause()

    def face(self, psi: float) -> None:
        self.yaw = psi

    def step(self, ctx, dt: float) -> Guidance:
        s, nav = ctx.settings, ctx.nav
        home = ctx.home or ctx.pos
        if nav.state is MissionState.COMPLETE and self.landing:
            return self.descent.step(ctx, dt, self.yaw)
        out = nav.step(NavContext(ctx.t, ctx.pos, ctx.psi, ctx.landed, home,
                                  s.takeoff_alt, s.acceptance_radius))
        if out.rtl:
            ctx.switch(Mode.RTL, "Mission: Mode AUTO.RTL")
            return ctx.task.step(ctx, dt)
        if out.land:
            if not self.landing:
                self.landing = True
                self.descent = Descent((out.pos[0], out.pos[1]), ctx.pos[2])
                self.yaw = ctx.psi
            return self.descent.step(ctx, dt, self.yaw)
        self.landing = False
        return Guidance(out.pos, roi_yaw(ctx, out.yaw, self.yaw, out.pos), Motors.FLY,
                        speed=cruise(ctx, out.speed or nav.speed))
