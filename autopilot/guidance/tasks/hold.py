"""AUTO.LOITER (PX4's Hold): stay at a point, facing the held heading or the region of
interest; DO_REPOSITION, DO_CHANGE_ALTITUDE and DO_PAUSE_CONTINUE move or start the hold.

An offboard-loss failsafe hold remembers when it began (:attr:`Hold.failsafe_since`): the
failsafes land it after SIL_OBL_LAND_T; any new mode or reposition ends that.
"""

from __future__ import annotations

from autopilot.guidance.modes import Mode
from autopilot.guidance.tasks.base import Task, cruise, roi_yaw
from autopilot.guidance.types import Guidance, Motors, Rejected


class Hold(Task):
    mode = Mode.LOITER

    def __init__(self) -> None:
        self.pos: tuple = (0.0, 0.0, 0.0)  # where it holds, NWU [m]
        self.yaw = 0.0  # the heading held, psi [rad]
        self.failsafe_since: float | None = None  # sim time an offboard-loss hold began
        self.paused: Mode | None = None  # the mode DO_PAUSE_CONTINUE paused

    def enter(self, ctx) -> None:
        self.pos, self.yaw = ctx.pos, ctx.psi
        self.failsafe_since = None

    def leave(self, ctx) -> None:
        self.failsafe_since = None

    def resume_at(self, pos: tuple, yaw: float) -> None:
        """Hold at ``pos`` with ``yaw`` (a finished takeoff hands its target on)."""
        self.pos, self.yaw = pos, yaw
        self.failsafe_since = None

    def face(self, psi: float) -> None:
        self.yaw = psi

    def step(self, ctx, dt: float) -> Guidance:
        return Guidance(self.pos, roi_yaw(ctx, self.yaw, self.yaw), Motors.FLY,
                        speed=cruise(ctx, ctx.commanded_speed))

    # --- the commands that hold ---------------------------------------------------------

    def reposition(self, ctx, pos: tuple, yaw: float | None, speed: float | None = None) -> None:
        """DO_REPOSITION: hold at ``pos`` (NWU; None items keep the current value).

        All None is QGC's pause: hold where the vehicle is. Otherwise a None item keeps the
        *setpoint* when already holding (QGC's change altitude keeps the held x/y, as PX4
        keeps its setpoint's lat/lon), the current position in any other mode."""
        home_z = ctx.home[2] if ctx.home else 0.0
        if pos[2] is not None and pos[2] < home_z:
            raise Rejected("Reposition denied: altitude below home")
        if not ctx.armed or ctx.landed:
            raise Rejected("Reposition denied: not flying")
        ctx.check_target(pos)
        holding = ctx.mode is Mode.LOITER
        keep = self.pos if holding and any(v is not None for v in pos) else ctx.pos
        tgt = tuple(keep[i] if pos[i] is None else pos[i] for i in range(3))
        if not holding:
            ctx.switch(Mode.LOITER, "Mode AUTO.LOITER")
        self.failsafe_since = None
        self.pos = tgt
        self.yaw = ctx.psi if yaw is None else yaw
        ctx.commanded_speed = speed
        ctx.event("Reposition" if tgt != ctx.pos else "Pause: holding")

    def change_altitude(self, ctx, z: float) -> None:
        """DO_CHANGE_ALTITUDE: hold at altitude ``z`` (NWU), x/y kept."""
        if z < (ctx.home[2] if ctx.home else 0.0):
            raise Rejected("Change altitude denied: altitude missing or below home")
        self.reposition(ctx, (None, None, z), None)

    def pause(self, ctx) -> None:
        """DO_PAUSE_CONTINUE 0: hold here; continue resumes the mode paused."""
        mode = ctx.mode
        self.reposition(ctx, (None, None, None), None)
        if mode is not Mode.LOITER:
            self.paused = mode

    def resume(self, ctx) -> None:
        """DO_PAUSE_CONTINUE 1: back to the mode the pause interrupted."""
        mode, self.paused = self.paused, None
        if mode is None or ctx.mode is not Mode.LOITER:
            raise Rejected("Continue denied: nothing paused")
        ctx.set_mode(mode)
