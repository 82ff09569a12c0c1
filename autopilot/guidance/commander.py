"""Commander: arming, modes and what each mode flies, as a pure state machine on sim time.

It decides *where* the vehicle should be (a :class:`Guidance`: target position, heading,
and whether motors are off, idling or flying); the :class:`~autopilot.control.cascade.Controller`
decides *how*. Behaviour follows PX4 where clients rely on it (MAVLINK.md):

- a finished AUTO.TAKEOFF holds in AUTO.LOITER at the takeoff altitude;
- AUTO.LAND descends at ``land_speed``, detects touchdown and disarms ``disarm_land_delay``
  seconds later; an armed vehicle that never takes off disarms after ``disarm_preflight``;
- AUTO.RTL climbs to ``rtl_alt`` (if lower), flies home, lands;
- OFFBOARD flies the last external setpoint (any mix of position, velocity, acceleration,
  yaw, yaw rate) and can only be entered while setpoints stream; when the stream stops for
  ``offboard_loss_timeout`` the vehicle fails safe (COM_OBL_RC_ACT: hold, RTL or land; after a
  hold it lands ``offboard_loss_land_delay`` seconds later);
- AUTO.MISSION flies the mission through :class:`~autopilot.guidance.navigator.Navigator`; arming in
  AUTO.MISSION starts it (QGC's order), on the ground it takes off first;
- DO_REPOSITION holds (AUTO.LOITER) at a new position;
- a takeoff or mode request while disarmed is accepted and flown once armed (QGC's order).

Positions are NWU [m], headings the paper's psi [rad]; all times are sim seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import MissionState, NavContext, Navigator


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
    speed: float | None = None  # horizontal reference speed cap [m/s]; None = unchanged


NONE3 = (None, None, None)


@dataclass(frozen=True)
class Setpoint:
    """An external (offboard) target; per axis, None = that field is ignored (type_mask)."""

    pos: tuple  # (x, y, z) NWU [m], items may be None
    yaw: float | None  # psi [rad] or None
    t: float  # sim time it arrived [s]
    wall: float  # wall-clock time it arrived [s] (stream liveness, see offboard_alive)
    vel: tuple = NONE3  # NWU [m/s], items may be None
    acc: tuple = NONE3  # NWU [m/s^2], items may be None
    yaw_rate: float | None = None  # psi rate [rad/s] or None
    stamp: float | None = None  # sim time the setpoint is valid at (its time_boot_ms), if given

    @property
    def position_only(self) -> bool:
        return all(v is None for v in self.vel + self.acc) and self.yaw_rate is None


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
    offboard_loss_action: int = 5  # COM_OBL_RC_ACT: 3 RTL, 4 land, anything else hold
    offboard_loss_land_delay: float = 10.0  # SIL_OBL_LAND_T: hold this long, then land [s]; < 0 never
    cruise_speed: float = 2.0  # MPC_XY_CRUISE (capped by MPC_XY_VEL_MAX) [m/s]
    xy_vel_max: float = 2.0  # MPC_XY_VEL_MAX: horizontal speed cap of every mode [m/s]
    offboard_z_speed: float = 1.0  # a position-only z among feedforward axes moves this fast [m/s]
    fence_hor: float = 0.0  # GF_MAX_HOR_DIST: horizontal distance from home [m]; 0 = off
    fence_ver: float = 0.0  # GF_MAX_VER_DIST: height above home [m]; 0 = off
    fence_action: int = 2  # GF_ACTION: 0 none, 1 warn, 2 hold, 3 RTL, 4 terminate, 5 land
    dl_loss_timeout: float = 10.0  # COM_DL_LOSS_T: GCS heartbeat silence that counts as lost [s]
    dl_loss_action: int = 0  # NAV_DLL_ACT: 0 none (PX4's default), 1 hold, 2 RTL, 3 land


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
        self._takeoff_rel: float | None = None  # requested takeoff altitude above home [m]
        self._land_xy: tuple = (0.0, 0.0)
        self._land_z = 0.0  # descending altitude reference in LAND
        self._rtl_phase = 0  # 0 climb, 1 return, 2 land
        self._landed_since: float | None = None  # sim time the vehicle was first seen landed
        self._armed_at = 0.0
        self._has_flown = False  # since arming
        self._fence_breached = False  # outside the fence, action taken (until back inside)
        self._gcs_seen: tuple | None = None  # (sim t, wall) of the last GCS heartbeat
        self._dl_lost = False  # data link declared lost (until a GCS heartbeat returns)
        self.nav = Navigator()
        self._hold_speed: float | None = None  # DO_REPOSITION speed [m/s]
        self._mission_landing = False  # the mission's NAV_LAND is descending
        self._failsafe_since: float | None = None  # offboard-loss hold began [sim s]
        self._ob_pos = [0.0, 0.0, 0.0]  # offboard: integrated position target NWU [m]
        self._ob_vel = [0.0, 0.0, 0.0]  # offboard: integrated velocity target NWU [m/s]
        self._ob_yaw = 0.0  # offboard: integrated / held heading [rad]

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
        if mode is Mode.MISSION and not self.nav.items:
            raise Rejected("AUTO.MISSION denied: no mission uploaded")
        if mode is Mode.OFFBOARD and not self.offboard_alive(wall):
            raise Rejected("Switching to OFFBOARD denied: no setpoint stream")
        if mode is Mode.RTL and self.home is None:
            raise Rejected("RTL denied: no home position")
        if mode is not self.mode:
            if mode is Mode.TAKEOFF:
                self._takeoff_rel = None  # the mode without a command: MIS_TAKEOFF_ALT
            self._enter(mode)
            self._event(f"Mode {mode.px4_name}")

    def takeoff(self, alt_rel: float | None) -> None:
        """Climb to ``alt_rel`` metres above home (None: MIS_TAKEOFF_ALT)."""
        alt = self.settings.takeoff_alt if alt_rel is None else alt_rel
        if not (math.isfinite(alt) and alt > 0.0):
            raise Rejected(f"Takeoff denied: altitude {alt} m is not above home")
        home_z = self.home[2] if self.home else 0.0
        self._takeoff_target = (self.pos[0], self.pos[1], home_z + alt)
        self._takeoff_rel = alt  # kept for a takeoff requested while disarmed (QGC, MAVProxy)
        if self.mode is not Mode.TAKEOFF:
            self._leave(self.mode)
            self.mode = Mode.TAKEOFF
            self._event("Mode AUTO.TAKEOFF")
        self._hold_yaw = self.psi

    def land(self) -> None:
        if self.mode is not Mode.LAND:
            self._enter(Mode.LAND)
            self._event("Mode AUTO.LAND")

    def offboard_setpoint(self, pos: tuple, yaw: float | None, wall: float, vel: tuple = NONE3,
                          acc: tuple = NONE3, yaw_rate: float | None = None,
                          stamp: float | None = None) -> None:
        """A new offboard target. ``stamp``: the sim time it was computed for, when the client
        stamped it with the vehicle's clock (time_boot_ms); used only if plausible (not in
        the future, at most 0.5 s old), else the arrival time counts."""
        self.check_target(pos)
        vel = NONE3 if vel is None else tuple(vel)  # None: the whole vector is not given
        acc = NONE3 if acc is None else tuple(acc)
        if stamp is not None and not (0.0 <= self.t - stamp <= 0.5):
            stamp = None
        self.setpoint = Setpoint(tuple(pos), yaw, self.t, wall, vel, acc, yaw_rate, stamp)

    def reposition(self, pos: tuple, yaw: float | None, speed: float | None = None) -> None:
        """DO_REPOSITION: hold at ``pos`` (NWU; None items keep the current value)."""
        if not self.armed or self.landed:
            raise Rejected("Reposition denied: not flying")
        self.check_target(pos)
        tgt = tuple(self.pos[i] if pos[i] is None else pos[i] for i in range(3))
        if self.mode is not Mode.LOITER:
            self._enter(Mode.LOITER)
            self._event("Mode AUTO.LOITER")
        self._failsafe_since = None
        self._hold = tgt
        self._hold_yaw = self.psi if yaw is None else yaw
        self._hold_speed = speed
        self._event("Reposition" if tgt != self.pos else "Pause: holding")

    def change_speed(self, speed: float | None) -> None:
        """DO_CHANGE_SPEED as a command: mission and reposition speed [m/s]; None = cruise."""
        self.nav.speed = speed
        self._hold_speed = speed

    def mission_changed(self, items: list) -> None:
        """A new (or cleared) mission: AUTO.MISSION holds if its mission went away."""
        self.nav.set_mission(items)
        if self.mode is Mode.MISSION:
            if items:
                self.nav.start()
            else:
                self._enter(Mode.LOITER)
                self._event("Mission cleared: Mode AUTO.LOITER")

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

    # --- geofence and data link (PX4 GF_* and NAV_DLL_ACT semantics) --------------------

    def fence_violation(self, pos: tuple) -> str | None:
        """Why ``pos`` (NWU; None items are not checked) is outside the fence, or None."""
        s, home = self.settings, self.home or (0.0, 0.0, 0.0)
        if s.fence_hor > 0 and pos[0] is not None and pos[1] is not None:
            d = math.hypot(pos[0] - home[0], pos[1] - home[1])
            if d > s.fence_hor:
                return f"{d:.1f} m from home, fence {s.fence_hor:g} m"
        if s.fence_ver > 0 and pos[2] is not None and pos[2] - home[2] > s.fence_ver:
            return f"{pos[2] - home[2]:.1f} m above home, fence {s.fence_ver:g} m"
        return None

    def check_target(self, pos: tuple) -> None:
        """Refuse a target outside the fence (setpoints, reposition)."""
        why = self.fence_violation(pos)
        if why is not None:
            raise Rejected(f"Target outside geofence: {why}")

    def gcs_heartbeat(self, wall: float) -> None:
        """A ground station's HEARTBEAT arrived (any link)."""
        self._gcs_seen = (self.t, wall)
        if self._dl_lost:
            self._dl_lost = False
            self._event("Data link regained")

    def _failsafe_mode(self, action: int, why: str) -> None:
        """Apply a PX4 failsafe action code: hold / RTL / land / terminate."""
        if action == 4:  # flight termination: motors off, the vehicle falls
            self.armed = False
            self._leave(self.mode)
            self._event(f"{why}: flight terminated")
            return
        target = {2: Mode.LOITER, 3: Mode.RTL, 5: Mode.LAND}.get(action)
        if target is None:
            self._event(f"{why}: warning only")
            return
        if target is Mode.RTL and self.home is None:
            target = Mode.LAND
        if self.mode is not target:
            self._enter(target)
        self._event(f"{why}: Mode {target.px4_name}")

    def _check_failsafes(self, wall: float | None) -> None:
        s = self.settings
        if self.landed:
            return
        why = self.fence_violation(self.pos)
        if why is None:
            self._fence_breached = False
        elif not self._fence_breached and s.fence_action:
            self._fence_breached = True
            self._failsafe_mode(s.fence_action, f"Geofence breached ({why})")
        if s.dl_loss_action and self._gcs_seen is not None and not self._dl_lost:
            t_seen, wall_seen = self._gcs_seen
            sim_lost = self.t - t_seen > s.dl_loss_timeout
            # clients send heartbeats on the wall clock: lost only when both clocks agree
            wall_lost = wall is None or wall - wall_seen > s.dl_loss_timeout
            if sim_lost and wall_lost:
                self._dl_lost = True
                self._failsafe_mode({1: 2, 2: 3, 3: 5}.get(s.dl_loss_action, 2), "Data link lost")

    def new_world(self) -> None:
        """The simulator restarted (its clock went back): the vehicle is somewhere new.

        Nothing of the old flight applies: disarm, forget home and the offboard setpoint,
        hold (the next state sample sets home again).
        """
        was_armed = self.armed
        self.armed = False
        self.home = None
        self.setpoint = None
        self._takeoff_target = None
        self.mode = Mode.LOITER
        self._event("Simulator restarted: " + ("disarmed, " if was_armed else "") + "home reset")

    # --- mode logic ---------------------------------------------------------------------

    def _event(self, text: str) -> None:
        self.events.append(text)

    def _leave(self, old: Mode) -> None:
        if old is Mode.MISSION:
            self.nav.pause()
        self._failsafe_since = None

    def _enter(self, mode: Mode) -> None:
        self._leave(self.mode)
        self.mode = mode
        self._hold_speed = None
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
                self._takeoff_target = None  # computed when armed, from where it stands then
        elif mode is Mode.MISSION:
            self._mission_landing = False
            self._hold, self._hold_yaw = self.pos, self.psi
            if self.armed:
                self.nav.start()
        elif mode is Mode.OFFBOARD:
            self._ob_pos, self._ob_vel, self._ob_yaw = list(self.pos), list(self.vel), self.psi

    def update(self, dt: float, wall: float | None = None) -> Guidance:
        """Advance one control period; returns what to fly."""
        s = self.settings
        if not self.armed:
            return Guidance(self.pos, self.psi, Motors.OFF)
        self._check_failsafes(wall)
        if not self.armed:  # terminated
            return Guidance(self.pos, self.psi, Motors.OFF)
        g = self._guidance(dt, wall)
        if self.landed and g.motors is Motors.FLY and g.pos[2] <= self.pos[2] + 0.05:
            g = Guidance(self.pos, self.psi, Motors.IDLE)  # nothing above us to fly to
        if self.landed and g.motors is Motors.IDLE and self._landed_since is not None:
            delay = s.disarm_land_delay if self._has_flown else s.disarm_preflight
            if self.t - self._landed_since >= delay:
                self.armed = False
                self._leave(self.mode)
                self._event("Disarmed: " + ("landed" if self._has_flown else "no takeoff"))
                return Guidance(self.pos, self.psi, Motors.OFF)
        return g

    def _guidance(self, dt: float, wall: float | None) -> Guidance:
        s = self.settings
        mode = self.mode
        if mode is Mode.TAKEOFF:
            if self._takeoff_target is None:
                home_z = self.home[2] if self.home else 0.0
                alt = s.takeoff_alt if self._takeoff_rel is None else self._takeoff_rel
                self._takeoff_target = (self.pos[0], self.pos[1], home_z + alt)
            tgt = self._takeoff_target
            if not self.landed and abs(self.pos[2] - tgt[2]) < s.takeoff_accept and abs(self.vel[2]) < 0.2:
                self.mode = Mode.LOITER
                self._hold = tgt
                self._event("Takeoff complete: Mode AUTO.LOITER")
            return Guidance(tgt, self._hold_yaw, Motors.FLY)
        if mode in (Mode.LOITER, Mode.POSCTL):
            if self._failsafe_since is not None and s.offboard_loss_land_delay >= 0 \
                    and self.t - self._failsafe_since >= s.offboard_loss_land_delay:
                self._enter(Mode.LAND)
                self._event("Failsafe: offboard lost, landing")
                return self._land(dt)
            return Guidance(self._hold, self._hold_yaw, Motors.FLY, speed=self._speed(self._hold_speed))
        if mode is Mode.LAND:
            return self._land(dt)
        if mode is Mode.RTL:
            return self._rtl(dt)
        if mode is Mode.OFFBOARD:
            if not self.offboard_alive(wall):
                return self._offboard_lost(dt, wall)
            return self._offboard(dt)
        if mode is Mode.MISSION:
            return self._mission(dt, wall)
        return Guidance(self.pos, self.psi, Motors.FLY)

    def _speed(self, want: float | None) -> float:
        """Horizontal reference speed cap: ``want`` (or cruise), never above MPC_XY_VEL_MAX."""
        s = self.settings
        return min(s.xy_vel_max, want if want and want > 0 else s.cruise_speed)

    def _offboard_lost(self, dt: float, wall: float | None) -> Guidance:
        s = self.settings
        act = s.offboard_loss_action
        if act == 3 and self.home is not None:
            self._enter(Mode.RTL)
            self._event("Failsafe: offboard lost, Mode AUTO.RTL")
            return self._rtl(dt)
        if act == 4:
            self._enter(Mode.LAND)
            self._event("Failsafe: offboard lost, Mode AUTO.LAND")
            return self._land(dt)
        self._enter(Mode.LOITER)
        self._failsafe_since = self.t
        self._event("Failsafe: offboard lost, Mode AUTO.LOITER")
        return Guidance(self._hold, self._hold_yaw, Motors.FLY)

    def _offboard(self, dt: float) -> Guidance:
        """Fly the setpoint; per axis: position, else integrated velocity, else acceleration."""
        sp, s = self.setpoint, self.settings
        if sp.position_only and None not in sp.pos:
            self._ob_pos, self._ob_vel = list(sp.pos), [0.0, 0.0, 0.0]
            if sp.yaw is not None:
                self._ob_yaw = sp.yaw
            return Guidance(sp.pos, sp.yaw, Motors.FLY)  # step target through the reference model
        pos, vel, acc = self._ob_pos, self._ob_vel, [0.0, 0.0, 0.0]
        # a trajectory setpoint (position with feedforward) is advanced along its own velocity
        # and acceleration until the next one arrives: a 20-50 Hz streamer would otherwise
        # leave a lag of v / rate in the position reference
        # from the client's stamp when it gave one: the transport delay then adds no lag
        tau = min(max(self.t - (sp.t if sp.stamp is None else sp.stamp), 0.0), 0.5)
        for i in range(3):
            if sp.pos[i] is not None:
                if sp.vel[i] is not None or sp.acc[i] is not None:
                    v0, a0 = sp.vel[i] or 0.0, sp.acc[i] or 0.0
                    pos[i] = sp.pos[i] + v0 * tau + 0.5 * a0 * tau * tau
                    vel[i] = v0 + a0 * tau
                else:  # a position axis among feedforward axes: approach at a bounded speed
                    vmax = s.xy_vel_max if i < 2 else s.offboard_z_speed
                    step = max(-vmax * dt, min(vmax * dt, sp.pos[i] - pos[i]))
                    pos[i], vel[i] = pos[i] + step, step / dt if dt > 0 else 0.0
                acc[i] = sp.acc[i] or 0.0
            elif sp.vel[i] is not None:
                vel[i] = sp.vel[i]
                acc[i] = sp.acc[i] or 0.0
                pos[i] += vel[i] * dt
            elif sp.acc[i] is not None:
                acc[i] = sp.acc[i]
                vel[i] += acc[i] * dt
                pos[i] += vel[i] * dt
            else:  # ignored axis: hold it
                vel[i] = 0.0
        if sp.yaw is not None:
            self._ob_yaw = sp.yaw
        elif sp.yaw_rate is not None:
            self._ob_yaw = math.remainder(self._ob_yaw + sp.yaw_rate * dt, 2 * math.pi)
        return Guidance(tuple(pos), self._ob_yaw, Motors.FLY, vel=tuple(vel), acc=tuple(acc))

    def _mission(self, dt: float, wall: float | None) -> Guidance:
        s = self.settings
        home = self.home or self.pos
        if self.nav.state is MissionState.COMPLETE and self._mission_landing:
            return self._land(dt)
        out = self.nav.step(NavContext(self.t, self.pos, self.psi, self.landed, home,
                                       s.takeoff_alt, s.acceptance_radius))
        self.events.extend(self.nav.events)
        self.nav.events.clear()
        if out.rtl:
            self._enter(Mode.RTL)
            self._event("Mission: Mode AUTO.RTL")
            return self._rtl(dt)
        if out.land:
            if not self._mission_landing:
                self._mission_landing = True
                self._land_xy, self._land_z = (out.pos[0], out.pos[1]), self.pos[2]
                self._hold_yaw = self.psi
            return self._land(dt)
        self._mission_landing = False
        return Guidance(out.pos, out.yaw, Motors.FLY, speed=self._speed(out.speed or self.nav.speed))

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
