"""Commander: arming, modes and what each mode flies, as a pure state machine on sim time.

It decides *where* the vehicle should be (a :class:`Guidance`: target position, heading,
and whether motors are off, idling or flying); the :class:`~autopilot.controller.Controller`
decides *how*. Behaviour follows PX4 where clients rely on it (MAVLINK.md):

- a finished AUTO.TAKEOFF holds in AUTO.LOITER at the takeoff altitude;
- AUTO.LAND descends at ``land_speed``, detects touchdown and disarms ``disarm_land_delay``
  seconds later; an armed vehicle that never takes off disarms after ``disarm_preflight``;
- AUTO.RTL climbs to ``rtl_alt`` (if lower), flies home, lands;
- OFFBOARD flies the last external setpoint and can only be entered while setpoints stream;
- a takeoff or mode request while disarmed is accepted and flown once armed (QGC's order).

Positions are NWU [m], headings the paper's psi [rad]; all times are sim seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from autopilot.modes import Mode


class Motors(Enum):
    OFF = 0  # disarmed: rotors stopped
    IDLE = 1  # armed on the ground, nothing to fly yet: rotors at w_min
    FLY = 2  # the controller flies


@dataclass(frozen=True)
class Guidance:
    pos: tuple  # target position (x, y, z) NWU [m]
    yaw: float | None  # heading psi [rad]; None = face the target (eq. 42)
    motors: Motors
    vel: tuple | None = None  # velocity feedforward NWU [m/s]; None = reference model
    acc: tuple | None = None  # acceleration feedforward NWU [m/s^2]; None = reference model


@dataclass(frozen=True)
class Setpoint:
    """An external (offboard) position target, optionally with velocity/acceleration."""

    pos: tuple  # (x, y, z) NWU [m]
    yaw: float | None  # psi [rad] or None
    t: float  # sim time it arrived [s]
    wall: float  # wall-clock time it arrived [s] (stream liveness, see offboard_alive)
    vel: tuple | None = None  # velocity feedforward NWU [m/s]
    acc: tuple | None = None  # acceleration feedforward NWU [m/s^2]

    def at(self, t: float) -> tuple[tuple, tuple | None, tuple | None]:
        """(pos, vel, acc) at sim time ``t``: a trajectory setpoint is advanced along its own
        velocity and acceleration until the next one arrives (a streamer's 20-50 Hz would
        otherwise leave a v/rate lag in the position reference)."""
        if self.vel is None and self.acc is None:
            return self.pos, None, None
        tau = min(max(t - self.t, 0.0), 0.5)
        v = self.vel or (0.0, 0.0, 0.0)
        a = self.acc or (0.0, 0.0, 0.0)
        pos = tuple(p + vi * tau + 0.5 * ai * tau * tau for p, vi, ai in zip(self.pos, v, a))
        vel = tuple(vi + ai * tau for vi, ai in zip(v, a))
        return pos, vel, self.acc


class Rejected(Exception):
    """A request refused now; the message is the STATUSTEXT sent to the ground."""


@dataclass
class Settings:
    takeoff_alt: float = 2.5  # MIS_TAKEOFF_ALT [m above home]
    takeoff_accept: float = 0.10  # altitude error at which a takeoff is done [m]
    land_speed: float = 0.7  # MPC_LAND_SPEED [m/s]
    rtl_alt: float = 5.0  # RTL_RETURN_ALT [m above home]
    acceptance_radius: float = 0.3  # NAV_ACC_RAD, used by RTL [m]
    disarm_land_delay: float = 2.0  # COM_DISARM_LAND [s]
    disarm_preflight: float = 10.0  # COM_DISARM_PRFLT [s]
    offboard_loss_timeout: float = 1.0  # COM_OF_LOSS_T [s]


class Commander:
    """Arming and mode logic for one vehicle."""

    def __init__(self, settings: Settings | None = None):
        self.settings = settings or Settings()
        self.armed = False
        self.mode = Mode.LOITER
        self.home: tuple | None = None  # NWU position of home (set at first state, at arming)
        self.pos = (0.0, 0.0, 0.0)  # latest vehicle position NWU
        self.vel = (0.0, 0.0, 0.0)
        self.psi = 0.0  # latest heading
        self.landed = True
        self.t = 0.0  # latest sim time
        self.setpoint: Setpoint | None = None
        self.events: list[str] = []  # human-readable changes since last drained (STATUSTEXT)
        self._hold: tuple = (0.0, 0.0, 0.0)  # position held in LOITER/POSCTL
        self._hold_yaw = 0.0
        self._takeoff_target: tuple | None = None
        self._land_xy: tuple = (0.0, 0.0)
        self._land_z = 0.0  # descending altitude reference in LAND
        self._rtl_phase = 0  # 0 climb, 1 return, 2 land
        self._landed_since: float | None = None  # sim time the vehicle was first seen landed
        self._armed_at = 0.0
        self._has_flown = False  # since arming

    # --- inputs -------------------------------------------------------------------------

    def on_state(self, t: float, X: tuple, landed: bool) -> None:
        self.t = t
        self.pos, self.vel, self.psi = (X[0], X[2], X[4]), (X[1], X[3], X[5]), X[10]
        if self.home is None:
            self.home = self.pos
        if landed and not self.landed:
            self._landed_since = t
        elif not landed:
            self._landed_since = None
            if self.armed:
                self._has_flown = True
        self.landed = landed

    def arm(self) -> None:
        if self.armed:
            return
        if not self.landed:
            raise Rejected("Arming denied: not landed")
        self.armed = True
        self._armed_at = self.t
        self._has_flown = False
        self._landed_since = self.t
        self.home = self.pos
        self._enter(self.mode)  # re-capture targets from where the vehicle stands now
        self._event("Armed by external command")

    def disarm(self, force: bool = False) -> None:
        if not self.armed:
            return
        if not self.landed and not force:
            raise Rejected("Disarming denied: not landed (use force to kill)")
        self.armed = False
        self._event("Disarmed" + (" (kill)" if force and not self.landed else ""))

    def set_mode(self, mode: Mode, wall: float | None = None) -> None:
        if mode is Mode.MISSION:
            raise Rejected("AUTO.MISSION: no mission support in this version")
        if mode is Mode.OFFBOARD and not self.offboard_alive(wall):
            raise Rejected("Switching to OFFBOARD denied: no setpoint stream")
        if mode is Mode.RTL and self.home is None:
            raise Rejected("RTL denied: no home position")
        if mode is not self.mode:
            self._enter(mode)
            self._event(f"Mode {mode.px4_name}")

    def takeoff(self, alt_rel: float | None) -> None:
        """Climb to ``alt_rel`` metres above home (None: MIS_TAKEOFF_ALT)."""
        alt = self.settings.takeoff_alt if alt_rel is None else alt_rel
        if not (math.isfinite(alt) and alt > 0.0):
            raise Rejected(f"Takeoff denied: altitude {alt} m is not above home")
        home_z = self.home[2] if self.home else 0.0
        self._takeoff_target = (self.pos[0], self.pos[1], home_z + alt)
        if self.mode is not Mode.TAKEOFF:
            self.mode = Mode.TAKEOFF
            self._event("Mode AUTO.TAKEOFF")
        self._hold_yaw = self.psi

    def land(self) -> None:
        if self.mode is not Mode.LAND:
            self._enter(Mode.LAND)
            self._event("Mode AUTO.LAND")

    def offboard_setpoint(self, pos: tuple, yaw: float | None, wall: float,
                          vel: tuple | None = None, acc: tuple | None = None) -> None:
        self.setpoint = Setpoint(pos, yaw, self.t, wall, vel, acc)

    def offboard_alive(self, wall: float | None) -> bool:
        """Setpoints arrive: one within COM_OF_LOSS_T of sim time, or of wall time.

        Wall time counts too because a client streams at a wall-clock rate: at --speed 0
        the sim may run 20x faster, and 20 Hz in wall time is 1 Hz in sim time.
        """
        sp = self.setpoint
        if sp is None:
            return False
        limit = self.settings.offboard_loss_timeout
        if self.t - sp.t <= limit:
            return True
        return wall is not None and wall - sp.wall <= limit

    # --- mode logic ---------------------------------------------------------------------

    def _event(self, text: str) -> None:
        self.events.append(text)

    def _enter(self, mode: Mode) -> None:
        self.mode = mode
        if mode in (Mode.LOITER, Mode.POSCTL):
            self._hold, self._hold_yaw = self.pos, self.psi
        elif mode is Mode.LAND:
            self._land_xy, self._land_z, self._hold_yaw = (self.pos[0], self.pos[1]), self.pos[2], self.psi
        elif mode is Mode.RTL:
            self._rtl_phase, self._hold_yaw = 0, self.psi
            self._hold = self.pos
        elif mode is Mode.TAKEOFF:
            self._hold_yaw = self.psi
            if self._takeoff_target is None or self.landed:
                self._takeoff_target = None  # computed from MIS_TAKEOFF_ALT when armed

    def update(self, dt: float, wall: float | None = None) -> Guidance:
        """Advance one control period; returns what to fly."""
        s = self.settings
        if not self.armed:
            return Guidance(self.pos, self.psi, Motors.OFF)
        g = self._guidance(dt, wall)
        if self.landed and g.motors is Motors.FLY and g.pos[2] <= self.pos[2] + 0.05:
            g = Guidance(self.pos, self.psi, Motors.IDLE)  # nothing above us to fly to
        if self.landed and g.motors is Motors.IDLE and self._landed_since is not None:
            delay = s.disarm_land_delay if self._has_flown else s.disarm_preflight
            if self.t - self._landed_since >= delay:
                self.armed = False
                self._event("Disarmed: " + ("landed" if self._has_flown else "no takeoff"))
                return Guidance(self.pos, self.psi, Motors.OFF)
        return g

    def _guidance(self, dt: float, wall: float | None) -> Guidance:
        s = self.settings
        mode = self.mode
        if mode is Mode.TAKEOFF:
            if self._takeoff_target is None:
                home_z = self.home[2] if self.home else 0.0
                self._takeoff_target = (self.pos[0], self.pos[1], home_z + s.takeoff_alt)
            tgt = self._takeoff_target
            if not self.landed and abs(self.pos[2] - tgt[2]) < s.takeoff_accept and abs(self.vel[2]) < 0.2:
                self.mode = Mode.LOITER
                self._hold = tgt
                self._event("Takeoff complete: Mode AUTO.LOITER")
            return Guidance(tgt, self._hold_yaw, Motors.FLY)
        if mode in (Mode.LOITER, Mode.POSCTL):
            return Guidance(self._hold, self._hold_yaw, Motors.FLY)
        if mode is Mode.LAND:
            return self._land(dt)
        if mode is Mode.RTL:
            return self._rtl(dt)
        if mode is Mode.OFFBOARD:
            sp = self.setpoint
            if sp is None:  # cannot happen: entry requires a setpoint
                return Guidance(self.pos, self.psi, Motors.FLY)
            pos, vel, acc = sp.at(self.t)
            return Guidance(pos, sp.yaw, Motors.FLY, vel, acc)
        return Guidance(self.pos, self.psi, Motors.FLY)

    def _land(self, dt: float) -> Guidance:
        if self.landed:
            return Guidance(self.pos, self._hold_yaw, Motors.IDLE)
        # the altitude reference sinks at land_speed, never far below the vehicle
        self._land_z = max(self._land_z - self.settings.land_speed * dt, self.pos[2] - 1.0)
        return Guidance((self._land_xy[0], self._land_xy[1], self._land_z), self._hold_yaw, Motors.FLY)

    def _rtl(self, dt: float) -> Guidance:
        s = self.settings
        home = self.home or self.pos
        ret_z = max(home[2] + s.rtl_alt, self._hold[2])
        if self._rtl_phase == 0:
            tgt = (self._hold[0], self._hold[1], ret_z)
            if self.landed and not self.armed:
                return Guidance(self.pos, self.psi, Motors.OFF)
            if abs(self.pos[2] - ret_z) < s.acceptance_radius:
                self._rtl_phase = 1
            return Guidance(tgt, self._hold_yaw, Motors.FLY)
        if self._rtl_phase == 1:
            tgt = (home[0], home[1], ret_z)
            if math.dist(self.pos, tgt) < s.acceptance_radius:
                self._rtl_phase = 2
                self._land_xy, self._land_z = (home[0], home[1]), self.pos[2]
            return Guidance(tgt, None, Motors.FLY)
        return self._land(dt)
