"""Mission execution (AUTO.MISSION): which item is active and where it wants the vehicle.

Pure and on sim time, like PX4's navigator: :class:`Navigator` steps through
:class:`NavItem` s (mission items already converted to the local NWU frame by
:mod:`autopilot.mavlink.mission`) and returns a :class:`NavTarget` per control step; the commander
flies it. Items:

- NAV_WAYPOINT (16): fly there; reached inside the acceptance radius (param2, else
  NAV_ACC_RAD); then hold param1 seconds; param4 yaw [deg] (NaN: face the target).
- NAV_LOITER_TIME (19): like a waypoint, holding param1 seconds.
- NAV_DELAY (93): hold where the vehicle is for param1 seconds (time-of-day form unsupported:
  no wait).
- NAV_TAKEOFF (22): climb at the current x/y to the item's altitude.
- NAV_LAND (21): fly to the item's x/y (0/0: here) at the current altitude, then land; the
  mission completes on touchdown.
- NAV_RETURN_TO_LAUNCH (20): the mission completes and the vehicle switches to AUTO.RTL.
- DO_CHANGE_SPEED (178): param2 > 0 sets the horizontal speed [m/s], -1 restores cruise.
- DO_JUMP (177): jump to item param1, param2 times (then continue).
- DO_SET_ROI_LOCATION (195): face that location from now on; DO_SET_ROI_WPNEXT_OFFSET (196):
  face the waypoint flown to, plus param7 yaw offset [deg]; DO_SET_ROI_NONE (197): no ROI.
- anything else: reported as skipped (STATUSTEXT), the mission goes on.

Started on the ground (armed, landed) at an item that is not a takeoff or a landing, the
vehicle first climbs vertically to the higher of MIS_TAKEOFF_ALT and that item's altitude
(PX4 inserts a takeoff too). After the last item it holds there, mission state COMPLETE.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from sil_contract.frames import yaw_ned_to_paper

NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF, NAV_DELAY = 16, 19, 20, 21, 22, 93
DO_JUMP, DO_CHANGE_SPEED = 177, 178
DO_SET_ROI_LOCATION, DO_SET_ROI_WPNEXT_OFFSET, DO_SET_ROI_NONE = 195, 196, 197
ROI_ITEMS = {DO_SET_ROI_LOCATION, DO_SET_ROI_WPNEXT_OFFSET, DO_SET_ROI_NONE}
ROI_NEXT_WAYPOINT = "next waypoint"  # roi = (ROI_NEXT_WAYPOINT, yaw offset psi [rad])
SUPPORTED = {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF, NAV_DELAY,
             DO_JUMP, DO_CHANGE_SPEED} | ROI_ITEMS
_POSITION_ITEMS = {NAV_WAYPOINT, NAV_LOITER_TIME}


class MissionState(IntEnum):
    """MISSION_CURRENT.mission_state (MAVLink MISSION_STATE)."""

    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


@dataclass(frozen=True)
class NavItem:
    """One mission item in the local frame."""

    seq: int
    command: int
    x: float | None  # NWU [m]; None: where the vehicle is when the item starts
    y: float | None
    z: float | None  # NWU [m]; None: current altitude
    z_relative: bool  # z is above home (home's z added when flown) rather than absolute
    p1: float = 0.0
    p2: float = 0.0
    p3: float = 0.0
    p4: float = math.nan


@dataclass(frozen=True)
class NavTarget:
    pos: tuple  # NWU [m]
    yaw: float | None  # paper psi [rad]; None = face the target
    speed: float | None  # horizontal speed cap [m/s]; None = cruise
    land: bool = False  # descend at pos's x/y (the commander's landing logic)
    rtl: bool = False  # switch to AUTO.RTL


@dataclass
class NavContext:
    t: float  # sim time [s]
    pos: tuple  # vehicle NWU [m]
    psi: float
    landed: bool
    home: tuple  # NWU [m]
    takeoff_alt: float  # MIS_TAKEOFF_ALT [m]
    acceptance_radius: float  # NAV_ACC_RAD [m]


class Navigator:
    def __init__(self) -> None:
        self.items: list[NavItem] = []
        self.current = 0  # seq of the active item
        self.state = MissionState.NO_MISSION
        self.reached: list[int] = []  # MISSION_ITEM_REACHED to send (drained by the vehicle)
        self.events: list[str] = []  # STATUSTEXT to send (drained by the commander)
        self.changed = False  # current or state changed since last drained (MISSION_CURRENT)
        self.speed: float | None = None  # DO_CHANGE_SPEED [m/s]
        self.roi = None  # region of interest the heading faces (the commander reads it)
        self._jumps: dict[int, int] = {}  # DO_JUMP seq -> repeats left
        self._item_start: float | None = None  # sim time the active item began
        self._arrived: float | None = None  # sim time the active item's position was reached
        self._target: tuple | None = None  # resolved position of the active item
        self._climb: tuple | None = None  # implicit takeoff target (started on the ground)
        self._hold: tuple | None = None  # where to stay when complete

    # --- mission management -------------------------------------------------------------

    def set_mission(self, items: list[NavItem]) -> None:
        self.items = list(items)
        self.roi = None  # a new mission starts without a region of interest (PX4)
        self.state = MissionState.NOT_STARTED if self.items else MissionState.NO_MISSION
        self._restart(0)

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items):
            return False
        self._restart(seq)
        if self.state is MissionState.COMPLETE:
            self.state = MissionState.PAUSED
        return True

    def _restart(self, seq: int) -> None:
        self.current = seq
        self.speed = None
        self._jumps = {it.seq: int(it.p2) for it in self.items if it.command == DO_JUMP}
        self._reset_item()
        self._climb = None
        self.changed = True

    def _reset_item(self) -> None:
        self._item_start = self._arrived = self._target = None

    def start(self) -> None:
        """Entering AUTO.MISSION (or arming in it)."""
        if not self.items:
            return
        if self.state is MissionState.COMPLETE:
            self._restart(0)
        self.state = MissionState.ACTIVE
        self._reset_item()
        self.changed = True

    def pause(self) -> None:
        """Leaving AUTO.MISSION: resume here later."""
        if self.state is MissionState.ACTIVE:
            self.state = MissionState.PAUSED
            self.changed = True

    # --- execution ----------------------------------------------------------------------

    def step(self, ctx: NavContext) -> NavTarget:
        if self.state is not MissionState.ACTIVE or not self.items:
            return NavTarget(self._hold or ctx.pos, None, self.speed)
        for _ in range(2 * len(self.items) + 2):  # bounded: DO items cost no time
            item = self.items[self.current]
            out = self._run(item, ctx)
            if out is not None:
                return out
        self.events.append("Mission: too many jumps in one step, holding")
        return NavTarget(ctx.pos, None, self.speed)

    def _advance(self, ctx: NavContext, reached: bool = True) -> None:
        item = self.items[self.current]
        if reached:
            self.reached.append(item.seq)
        self._reset_item()
        self.changed = True
        if self.current + 1 >= len(self.items):
            self.state = MissionState.COMPLETE
            self._hold = ctx.pos
            self.events.append("Mission finished, holding")
        else:
            self.current += 1

    def _resolve(self, item: NavItem, ctx: NavContext) -> tuple:
        x = ctx.pos[0] if item.x is None else item.x
        y = ctx.pos[1] if item.y is None else item.y
        if item.z is None:
            z = ctx.pos[2]
        else:
            z = item.z + (ctx.home[2] if item.z_relative else 0.0)
        return (x, y, z)

    def _run(self, item: NavItem, ctx: NavContext) -> NavTarget | None:
        """The target for ``item``, or None when it finished without taking time."""
        c = item.command
        if self._item_start is None:
            self._item_start = ctx.t
        if c == DO_CHANGE_SPEED:
            self.speed = item.p2 if item.p2 > 0 else None
            self._advance(ctx)
            return self._after(ctx)
        if c in ROI_ITEMS:
            if c == DO_SET_ROI_NONE:
                self.roi = None
            elif c == DO_SET_ROI_LOCATION:
                self.roi = self._resolve(item, ctx)
            else:  # yaw offset in param7 [deg]: held in z by the converter
                off = item.z if item.z is not None and math.isfinite(item.z) else 0.0
                self.roi = (ROI_NEXT_WAYPOINT, -math.radians(off))  # NED yaw offset -> paper psi
            self._advance(ctx)
            return self._after(ctx)
        if c == DO_JUMP:
            left = self._jumps.get(item.seq, 0)
            target = int(item.p1) if math.isfinite(item.p1) else -1
            if left != 0 and 0 <= target < len(self.items):
                self._jumps[item.seq] = left - 1 if left > 0 else left  # < 0: forever
                self.current = target
                self._reset_item()
                self.changed = True
                return None
            self._advance(ctx, reached=False)
            return self._after(ctx)
        if c not in SUPPORTED:
            self.events.append(f"Mission item {item.seq}: command {c} unsupported, skipped")
            self._advance(ctx, reached=False)
            return self._after(ctx)
        if self._target is None:
            self._target = self._resolve(item, ctx)
            if c in (NAV_TAKEOFF, NAV_DELAY):
                self._target = (ctx.pos[0], ctx.pos[1],
                                self._target[2] if c == NAV_TAKEOFF else ctx.pos[2])
            if ctx.landed and c not in (NAV_TAKEOFF, NAV_LAND, NAV_RTL):
                z = max(ctx.home[2] + ctx.takeoff_alt, self._target[2])
                self._climb = (ctx.pos[0], ctx.pos[1], z)
        if self._climb is not None:
            if abs(ctx.pos[2] - self._climb[2]) < max(0.15, 0.5 * ctx.acceptance_radius):
                self._climb = None
            else:
                return NavTarget(self._climb, None, self.speed)
        tgt = self._target
        yaw = yaw_ned_to_paper(math.radians(item.p4)) if math.isfinite(item.p4) else None
        if c == NAV_RTL:
            self._advance(ctx)
            self.state = MissionState.COMPLETE
            return NavTarget(ctx.pos, None, self.speed, rtl=True)
        if c == NAV_LAND:
            if self._arrived is None and math.hypot(ctx.pos[0] - tgt[0], ctx.pos[1] - tgt[1]) \
                    < ctx.acceptance_radius:
                self._arrived = ctx.t
            if self._arrived is None:
                return NavTarget((tgt[0], tgt[1], ctx.pos[2]), yaw, self.speed)
            if ctx.landed:
                self._advance(ctx)
                return NavTarget(ctx.pos, None, self.speed, land=True)
            return NavTarget(tgt, yaw, self.speed, land=True)
        if c == NAV_TAKEOFF:
            if abs(ctx.pos[2] - tgt[2]) < max(0.15, 0.5 * ctx.acceptance_radius):
                self._advance(ctx)
                return self._after(ctx)
            return NavTarget(tgt, None, self.speed)
        # waypoint, loiter time, delay: reach, then hold
        radius = item.p2 if c == NAV_WAYPOINT and item.p2 > 0 else ctx.acceptance_radius
        if self._arrived is None and math.dist(ctx.pos, tgt) < radius:
            self._arrived = ctx.t
        hold = item.p1 if math.isfinite(item.p1) and item.p1 > 0 else 0.0
        if self._arrived is not None and ctx.t - self._arrived >= hold:
            self._advance(ctx)
            return self._after(ctx)
        return NavTarget(tgt, yaw, self.speed)

    def _after(self, ctx: NavContext) -> NavTarget | None:
        """After an item finished: None to run the next one now, or the hold when complete."""
        if self.state is MissionState.COMPLETE:
            return NavTarget(self._hold or ctx.pos, None, self.speed)
        return None
