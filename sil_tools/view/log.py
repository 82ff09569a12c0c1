"""What the view draws, independent of where the data comes from (Zenoh, a tlog, the lab).

Entities (``<v>`` is the vehicle id), all on the ``sim_time`` timeline (integer
nanoseconds of sim time, so logged times are exact):

- ``world``: the local NED frame, declared ``ViewCoordinates.FRD`` (x North, y East,
  z Down), so the 3D view knows that up is -z and shows the flight upright;
- ``world/v<v>/body``: the vehicle's pose (a transform: translation NED, body FRD -> NED
  rotation), with its static geometry below it (``frame``, ``arms``, ``rotors``, ``nose``);
- ``world/v<v>/trail``: where it flew, line strips shown from the start to the time cursor;
- ``world/v<v>/reference``, ``/target``: the controller's reference and the commander's
  target position; ``world/v<v>/mission`` (+ ``/wp``): the mission's waypoints;
- ``plot/v<v>/...``: position (``pos/vehicle``, ``pos/reference``), tracking errors
  (``err/pos`` [m], ``err/att`` [deg]), attitude (``att/vehicle``, ``att/reference``) [deg],
  body rates [deg/s], rotor speeds [rad/s], thrust [N], battery [V], samples dropped;
- ``status/v<v>/mode``, ``/armed``: state changes; ``status/v<v>/summary``: a text line
  (mode, armed, battery, mission item); ``status/v<v>/log``: STATUSTEXT (tlog replay).

Rows are buffered and sent in columns at :meth:`FlightLog.flush` (a row-by-row log costs
~30x more per sample: measured).
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from autopilot.guidance.modes import from_custom_mode
from sil_contract import frames
from sil_contract.bus import observers

TIMELINE = "sim_time"
APP_ID = "sil-quad"
# vehicle 1's trail is pure green: the browser test finds the rendered 3D view by it
TRAIL_COLORS = ((0, 255, 0), (0, 170, 255), (255, 150, 0), (230, 0, 230), (0, 200, 160), (255, 60, 60))
BODY_COLOR = (255, 0, 255)
REFERENCE_COLOR = (255, 210, 0)
TARGET_COLOR = (255, 90, 0)
MISSION_COLOR = (110, 110, 255)
ROTOR_COLORS = ((230, 40, 40), (70, 70, 70), (70, 70, 70), (70, 70, 70))  # rotor 1 (front) red
TRAIL_SEGMENT = 25  # trail points per line strip (0.5 s at 50 Hz)
NAV_LAND = 21  # MAV_CMD_NAV_LAND


def ns(t: float) -> int:
    """Sim seconds -> integer nanoseconds on the timeline (exact, unlike a float duration)."""
    return int(round(t * 1e9))


def trail_color(vid: int) -> tuple:
    return TRAIL_COLORS[(vid - 1) % len(TRAIL_COLORS)]


def quat_xyzw(roll: float, pitch: float, yaw: float) -> tuple:
    """The body FRD -> world NED rotation of MAVLink (roll, pitch, yaw) (ZYX) as (x, y, z, w)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def blueprint(vehicle_ids) -> rrb.Blueprint:
    """One 3D view of every vehicle, and a tab of plots per vehicle."""
    ids = sorted(vehicle_ids) or [1]
    upto_cursor = rr.VisibleTimeRange(TIMELINE, start=rr.TimeRangeBoundary.infinite(),
                                      end=rr.TimeRangeBoundary.cursor_relative())
    view3d = rrb.Spatial3DView(
        name="3D (local NED, shown upright)", origin="world",
        overrides={f"world/v{v}/trail": rrb.VisibleTimeRanges([upto_cursor]) for v in ids},
        # from the south-west, above: a few metres around home in view (the user can orbit)
        eye_controls=rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=EYE, look_target=LOOK_AT,
                                       eye_up=(0.0, 0.0, -1.0)))
    panels = [_vehicle_panel(v) for v in ids]
    side = panels[0] if len(panels) == 1 else rrb.Tabs(*panels)
    return rrb.Blueprint(
        rrb.Horizontal(view3d, side, column_shares=[3, 2]),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state="following"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


EYE = (-8.5, -7.5, -7.7)  # NED [m]: the 3D view's initial camera
LOOK_AT = (-1.0, -1.0, -3.2)


def _vehicle_panel(v: int):
    p, s = f"plot/v{v}", f"status/v{v}"

    def plot(name: str, *entities: str):
        return rrb.TimeSeriesView(name=name, origin=p, contents=[f"{p}/{e}" for e in entities])
    return rrb.Vertical(
        rrb.Horizontal(
            rrb.TextDocumentView(name=f"vehicle {v}", origin=f"{s}/summary"),
            rrb.StateTimelineView(name="mode / armed", origin=s, contents=[f"{s}/mode", f"{s}/armed"]),
            column_shares=[1, 1.4]),
        rrb.Grid(
            plot("position NED: vehicle, reference [m]", "pos/vehicle", "pos/reference"),
            plot("tracking error, position [m]", "err/pos"),
            plot("attitude: vehicle, reference [deg]", "att/vehicle", "att/reference"),
            plot("tracking error, attitude [deg]", "err/att"),
            plot("body rates FRD [deg/s]", "rates"),
            plot("rotor speeds [rad/s]", "rotors"),
            plot("thrust u1 [N]", "thrust"),
            plot("battery [V], samples dropped", "battery", "dropped"),
            grid_columns=2),
        row_shares=[1.5, 8],
        name=f"vehicle {v}",
    )


def new_recording(recording_id: str | None = None) -> rr.RecordingStream:
    """A recording on sim time only (no wall-clock timeline, no wall-clock properties)."""
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id, send_properties=False)
    rec.set_log_time_enabled(False)
    return rec


def declare_world(rec: rr.RecordingStream) -> None:
    rec.log("world", rr.ViewCoordinates.FRD, static=True)


class _Series:
    """Buffered rows of one entity: times [ns] and values."""

    __slots__ = ("t", "v")

    def __init__(self) -> None:
        self.t: list[int] = []
        self.v: list = []

    def add(self, t: int, value) -> None:
        self.t.append(t)
        self.v.append(value)

    def take(self):
        t, v = self.t, self.v
        self.t, self.v = [], []
        return np.array(t, dtype="timedelta64[ns]"), v


_XYZ = ((220, 50, 50), (40, 160, 40), (50, 90, 230))  # N / roll, E / pitch, D / yaw
_XYZ_REF = ((245, 160, 160), (150, 215, 150), (160, 180, 250))  # the same, lighter: references
_ROTORS = ((230, 40, 40), (240, 150, 0), (40, 140, 230), (140, 60, 200))
_SCALARS = {  # entity under plot/v<v>: series names, colours
    "pos/vehicle": (("N", "E", "D"), _XYZ),
    "pos/reference": (("N ref", "E ref", "D ref"), _XYZ_REF),
    "err/pos": (("N", "E", "D"), _XYZ),
    "err/att": (("roll", "pitch", "yaw"), _XYZ),
    "att/vehicle": (("roll", "pitch", "yaw"), _XYZ),
    "att/reference": (("roll ref", "pitch ref", "yaw ref"), _XYZ_REF),
    "rates": (("p", "q", "r"), _XYZ),
    "rotors": (("w1", "w2", "w3", "w4"), _ROTORS),
    "thrust": (("u1",), ((90, 90, 90),)),
    "battery": (("V",), ((200, 120, 0),)),
    "dropped": (("dropped",), ((230, 0, 0),)),
}


class FlightLog:
    """One vehicle's entities in a recording; feed it rows, then :meth:`flush`."""

    def __init__(self, rec: rr.RecordingStream, vid: int, arm_length: float = 0.23,
                 error_of: str = "reference"):
        self.rec, self.vid = rec, vid
        self.error_of = error_of  # what err/pos is measured against: "reference" or "setpoint"
        self.w, self.p, self.s = f"world/v{vid}", f"plot/v{vid}", f"status/v{vid}"
        self._scalars = {name: _Series() for name in _SCALARS}
        self._pose = _Series()  # (pos NED, quaternion xyzw)
        self._points = {"reference": _Series(), "target": _Series()}
        self._trail_last: tuple | None = None
        self._state: tuple | None = None  # (mode, armed) last logged
        self._summary: str | None = None
        self._mission: tuple | None = None
        self.last_t: int | None = None  # newest pose time [ns]
        self.status_t: int | None = None  # newest autopilot status time [ns]
        self._static(arm_length)

    def _static(self, arm: float) -> None:
        rec, w, p = self.rec, self.w, self.p
        rotors = [(arm, 0.0, 0.0), (0.0, arm, 0.0), (-arm, 0.0, 0.0), (0.0, -arm, 0.0)]  # "+": FRD
        rec.log(f"{w}/body", rr.TransformAxes3D(0.25), static=True)
        rec.log(f"{w}/body/frame", rr.Boxes3D(half_sizes=[(0.07, 0.07, 0.03)], colors=[BODY_COLOR],
                                              fill_mode="solid"), static=True)
        rec.log(f"{w}/body/arms", rr.LineStrips3D([[rotors[0], rotors[2]], [rotors[1], rotors[3]]],
                                                  colors=[BODY_COLOR], radii=0.015), static=True)
        rec.log(f"{w}/body/rotors", rr.Points3D(rotors, radii=0.07, colors=ROTOR_COLORS), static=True)
        rec.log(f"{w}/body/nose", rr.Arrows3D(vectors=[(0.4, 0.0, 0.0)], colors=[(230, 40, 40)]),
                static=True)
        rec.log(f"{w}/trail", rr.LineStrips3D.from_fields(colors=[trail_color(self.vid)], radii=0.025),
                static=True)
        rec.log(f"{w}/reference", rr.Points3D.from_fields(colors=[REFERENCE_COLOR], radii=0.06),
                static=True)
        rec.log(f"{w}/target", rr.Points3D.from_fields(colors=[TARGET_COLOR], radii=0.045),
                static=True)
        for name, (series, colors) in _SCALARS.items():
            if name == "err/pos" and self.error_of != "reference":
                series = tuple(f"{a} - {self.error_of}" for a in series)
            rec.log(f"{p}/{name}", rr.SeriesLines(names=list(series), colors=list(colors)), static=True)

    # --- rows ---------------------------------------------------------------------------

    def pose(self, t: int, pos_ned, rpy, rates_frd, w=None, battery_v: float = math.nan) -> None:
        """The vehicle at ``t`` [ns]: position NED [m], (roll, pitch, yaw) [rad], body rates
        FRD [rad/s], rotor speeds [rad/s] (None: unknown)."""
        pos_ned = tuple(pos_ned)
        self._pose.add(t, (pos_ned, quat_xyzw(*rpy)))
        sc = self._scalars
        sc["pos/vehicle"].add(t, pos_ned)
        sc["att/vehicle"].add(t, tuple(math.degrees(a) for a in rpy))
        sc["rates"].add(t, tuple(math.degrees(r) for r in rates_frd))
        if w is not None:
            sc["rotors"].add(t, tuple(w))
        if math.isfinite(battery_v):
            sc["battery"].add(t, (battery_v,))
        self.last_t = t

    def truth(self, sample: observers.TruthSample) -> None:
        """A true-state sample from the simulator (paper frames)."""
        pos, _, rpy, rates = frames.state_to_mavlink(sample.x)
        self.pose(ns(sample.t), pos, rpy, rates, sample.w, sample.battery[0])

    def reference(self, t: int, ref_ned, err_ned=None, att_ref=None, att_err=None) -> None:
        """The controller's reference position NED [m] and, when known, the position error
        NED [m], the attitude reference and error (roll, pitch, yaw) [rad]."""
        self._points["reference"].add(t, tuple(ref_ned))
        sc = self._scalars
        sc["pos/reference"].add(t, tuple(ref_ned))
        if err_ned is not None:
            sc["err/pos"].add(t, tuple(err_ned))
        if att_ref is not None:
            sc["att/reference"].add(t, tuple(math.degrees(a) for a in att_ref))
        if att_err is not None:
            sc["err/att"].add(t, tuple(math.degrees(a) for a in att_err))

    def target(self, t: int, target_ned) -> None:
        self._points["target"].add(t, tuple(target_ned))

    def thrust(self, t: int, u1: float) -> None:
        self._scalars["thrust"].add(t, (u1,))

    def dropped(self, t: int, count: int) -> None:
        self._scalars["dropped"].add(t, (float(count),))

    def status(self, st: observers.PilotStatus) -> None:
        """What the autopilot did (paper frames): references, errors, mode, battery."""
        t = ns(st.t)
        self.status_t = t
        if all(math.isfinite(v) for v in st.target):
            self.target(t, frames.nwu_to_ned(st.target))
        if st.has(observers.STATUS_FLAG_FLYING) and all(math.isfinite(v) for v in st.ref_pos):
            X = st.estimate
            est = frames.nwu_to_ned((X[0], X[2], X[4]))
            ref = frames.nwu_to_ned(st.ref_pos)
            att = frames.euler_paper_to_ned(X[6], X[8], X[10])
            att_ref = frames.euler_paper_to_ned(*st.att_ref)
            att_err = tuple(frames.wrap_pi(a - b) for a, b in zip(att, att_ref))
            self.reference(t, ref, tuple(a - b for a, b in zip(est, ref)), att_ref, att_err)
            self.thrust(t, st.u[0])
        mode = from_custom_mode(st.custom_mode)
        self.state(t, mode.px4_name if mode else f"custom_mode {st.custom_mode:#x}",
                   st.has(observers.STATUS_FLAG_ARMED), st.battery[0], st.battery[3],
                   (st.mission_current, st.mission_count), st.has(observers.STATUS_FLAG_FLYING))

    def state(self, t: int, mode: str, armed: bool, volts: float = math.nan,
              remaining: float = math.nan, mission: tuple | None = None, flying: bool | None = None) -> None:
        """Mode, armed and the text summary; logged only when they change."""
        rec = self.rec
        if (mode, armed) != self._state:
            rec.set_time(TIMELINE, duration=np.timedelta64(t, "ns"))
            if self._state is None or mode != self._state[0]:
                rec.log(f"{self.s}/mode", rr.StateChange(state=mode))
            if self._state is None or armed != self._state[1]:
                rec.log(f"{self.s}/armed", rr.StateChange(state="ARMED" if armed else "DISARMED"))
            self._state = (mode, armed)
        parts = [f"**{mode}**", "ARMED" if armed else "disarmed"]
        if flying is not None:
            parts.append("flying" if flying else "on the ground" if not armed else "idle")
        if math.isfinite(volts):
            parts.append(f"battery {volts:.1f} V" + (f" ({remaining * 100:.0f} %)" if math.isfinite(remaining) else ""))
        if mission and mission[1]:
            parts.append(f"mission item {mission[0]} of 0-{mission[1] - 1}")
        text = " · ".join(parts)
        if text != self._summary:
            rec.set_time(TIMELINE, duration=np.timedelta64(t, "ns"))
            rec.log(f"{self.s}/summary", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))
            self._summary = text

    def note(self, t: int, text: str) -> None:
        """A fixed summary text (Markdown) instead of the mode line."""
        self.rec.set_time(TIMELINE, duration=np.timedelta64(t, "ns"))
        self.rec.log(f"{self.s}/summary", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))

    def text(self, t: int, text: str) -> None:
        self.rec.set_time(TIMELINE, duration=np.timedelta64(t, "ns"))
        self.rec.log(f"{self.s}/log", rr.TextLog(text))

    def mission(self, t: int, waypoints_ned, labels=None) -> None:
        """The mission's positions NED [m] (logged when they change)."""
        wps = tuple(tuple(float(c) for c in p) for p in waypoints_ned)
        if wps == self._mission:
            return
        self._mission = wps
        rec = self.rec
        rec.set_time(TIMELINE, duration=np.timedelta64(t, "ns"))
        rec.log(f"{self.w}/mission", rr.LineStrips3D([wps] if len(wps) > 1 else [],
                                                     colors=[MISSION_COLOR], radii=0.015))
        rec.log(f"{self.w}/mission/wp", rr.Points3D(
            wps, radii=0.08, colors=[MISSION_COLOR],
            labels=list(labels) if labels is not None else [str(i) for i in range(len(wps))]))

    def mission_path(self, t: int, path: observers.MissionPath) -> None:
        """The autopilot's mission (NWU; items without a position are left out)."""
        wps, labels = [], []
        for seq, (command, x, y, z) in enumerate(path.items):
            if command == NAV_LAND and math.isnan(z):
                z = 0.0  # a landing at a position: drawn on the ground
            if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
                wps.append(frames.nwu_to_ned((x, y, z)))
                labels.append(str(seq))
        self.mission(t, wps, labels)

    # --- sending ------------------------------------------------------------------------

    def flush(self) -> int:
        """Send what is buffered, in columns; returns the number of poses sent."""
        rec, w, p = self.rec, self.w, self.p
        t, rows = self._pose.take()
        n = len(rows)
        if n:
            pos = np.array([r[0] for r in rows], dtype=np.float64)
            quat = np.array([r[1] for r in rows], dtype=np.float64)
            idx = [rr.TimeColumn(TIMELINE, duration=t)]
            rec.send_columns(f"{w}/body", indexes=idx,
                             columns=rr.Transform3D.columns(translation=pos, quaternion=quat))
            self._send_trail(t, pos)
        for name, series in self._points.items():
            tt, v = series.take()
            if v:
                rec.send_columns(f"{w}/{name}", indexes=[rr.TimeColumn(TIMELINE, duration=tt)],
                                 columns=rr.Points3D.columns(positions=np.array(v, dtype=np.float64)))
        for name, series in self._scalars.items():
            tt, v = series.take()
            if v:
                k = len(_SCALARS[name][0])
                a = np.array(v, dtype=np.float64).reshape(-1)
                rec.send_columns(f"{p}/{name}", indexes=[rr.TimeColumn(TIMELINE, duration=tt)],
                                 columns=rr.Scalars.columns(scalars=a).partition([k] * len(v)))
        return n

    def _send_trail(self, t: np.ndarray, pos: np.ndarray) -> None:
        """Line strips of at most TRAIL_SEGMENT points, each stamped at its last point and
        starting where the previous one ended (so the trail has no gaps)."""
        strips, times = [], []
        for a in range(0, len(pos), TRAIL_SEGMENT):
            seg = [tuple(q) for q in pos[a:a + TRAIL_SEGMENT]]
            if self._trail_last is not None:
                seg.insert(0, self._trail_last)
            self._trail_last = seg[-1]
            strips.append(seg)
            times.append(t[min(a + TRAIL_SEGMENT, len(pos)) - 1])
        self.rec.send_columns(
            f"{self.w}/trail", indexes=[rr.TimeColumn(TIMELINE, duration=np.array(times, dtype="timedelta64[ns]"))],
            columns=rr.LineStrips3D.columns(strips=strips))
