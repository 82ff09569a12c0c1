"""Ground truth as a queryable series: what the simulated vehicle really did, in NED, on sim time.

The simulator streams its exact state as MAVLink (ATTITUDE + LOCAL_POSITION_NED with the sim
time in ``time_boot_ms``, 50 Hz of sim time) on its own UDP port; :class:`TruthSeries` reads it
on a thread from the stack's start, so every sample is kept and every wait checks every
sample in order (a fast simulation passes a waypoint between two polls of a slow test).

Against an external vehicle (``--sil-connect``) there is no ground truth: the series is then
built from the vehicle's own telemetry (its estimate), waits still work on it, and the
``assert_*`` methods are skipped with a :class:`TruthSkipped` warning saying why.
"""

from __future__ import annotations

import math
import threading
import time
import warnings
from dataclasses import dataclass
from typing import Callable, Iterable, Optional, Sequence

from pymavlink import mavutil

from sil_tools.testing.waits import SafetyNet, SilTimeout, Timing

Point = Sequence[float]  # (north, east, down) [m]
ON_GROUND_D = -0.05  # [m] down: within 5 cm of the ground
CRASH_IMPACT_MPS = 1.5  # touchdown faster than this [m/s] is a crash (PX4 lands at 0.7 m/s)
CRASH_TILT_RAD = math.radians(60.0)  # rolled or pitched past this = lost control
SLICE_S = 0.005  # wall seconds between polls of a wait while nothing new arrived


class TruthSkipped(UserWarning):
    """A truth-based assertion was not checked (no ground truth: an external vehicle)."""


@dataclass(frozen=True)
class TruthSample:
    """The vehicle's state at sim time ``t``: NED position, velocity, attitude (rad) and its
    rates (rad/s, FRD body)."""

    t: float  # sim time [s]
    n: float
    e: float
    d: float
    vn: float
    ve: float
    vd: float
    roll: float
    pitch: float
    yaw: float
    rollspeed: float = 0.0
    pitchspeed: float = 0.0
    yawspeed: float = 0.0

    @property
    def pos(self) -> tuple[float, float, float]:
        return (self.n, self.e, self.d)

    @property
    def vel(self) -> tuple[float, float, float]:
        return (self.vn, self.ve, self.vd)

    @property
    def att(self) -> tuple[float, float, float]:
        return (self.roll, self.pitch, self.yaw)

    @property
    def speed(self) -> float:
        return math.sqrt(self.vn ** 2 + self.ve ** 2 + self.vd ** 2)

    @property
    def on_ground(self) -> bool:
        return self.d > ON_GROUND_D

    def distance_to(self, point: Point) -> float:
        return math.dist(self.pos, tuple(point))


def _segment_distance(p, a, b) -> float:
    ab = [bi - ai for ai, bi in zip(a, b)]
    ap = [pi - ai for ai, pi in zip(a, p)]
    den = sum(x * x for x in ab)
    k = 0.0 if den == 0 else max(0.0, min(1.0, sum(x * y for x, y in zip(ab, ap)) / den))
    return math.dist(p, [ai + k * x for ai, x in zip(a, ab)])


def path_distance(p: Point, path: Sequence[Point]) -> float:
    """Distance from ``p`` to the polyline through ``path`` (one point: to that point)."""
    if len(path) == 1:
        return math.dist(p, path[0])
    return min(_segment_distance(p, path[i], path[i + 1]) for i in range(len(path) - 1))


class TruthSeries:
    """Every truth sample of one vehicle since the stack started, with waits and assertions."""

    def __init__(self, port: Optional[int] = None, *, timing: Timing = Timing(),
                 pump: Optional[Callable[[float], None]] = None, label: str = "vehicle 1",
                 ground_truth: bool = True):
        self.samples: list[TruthSample] = []
        self.timing = timing
        self.label = label
        self.ground_truth = ground_truth  # False: the vehicle's own estimate (--sil-connect)
        self._pump = pump  # services the ground station's links while a wait polls
        self._att = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._att_t = None
        self._conn = None
        self._stop = threading.Event()
        self._thread = None
        if port is not None:
            self._conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254,
                                                    source_component=190)
            self._thread = threading.Thread(target=self._read, name=f"truth-{label}", daemon=True)
            self._thread.start()

    # ---- input -------------------------------------------------------------------------

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                m = self._conn.recv_match(blocking=True, timeout=0.1)
            except OSError:
                return  # closed
            if m is not None:
                self.feed(m)

    def feed(self, m) -> None:
        """Take one MAVLink message (ATTITUDE then LOCAL_POSITION_NED of the same instant)."""
        kind = m.get_type()
        if kind == "ATTITUDE":
            self._att = (m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed)
            self._att_t = m.time_boot_ms
        elif kind == "LOCAL_POSITION_NED":
            t = m.time_boot_ms / 1000.0
            if self.samples and t < self.samples[-1].t - 5.0:
                self.samples.clear()  # the simulator restarted: a new world, sim time from 0
            self.samples.append(TruthSample(t, m.x, m.y, m.z, m.vx, m.vy, m.vz, *self._att))

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
        if self._conn is not None:
            self._conn.close()

    # ---- queries -----------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.samples)

    @property
    def latest(self) -> Optional[TruthSample]:
        return self.samples[-1] if self.samples else None

    @property
    def t(self) -> Optional[float]:
        """Sim time of the latest sample [s] (None before the first)."""
        s = self.latest
        return s.t if s else None

    def at(self, t: float) -> TruthSample:
        """The last sample at or before sim time ``t``."""
        out = None
        for s in self.samples:
            if s.t > t:
                break
            out = s
        if out is None:
            raise ValueError(f"no truth sample at or before t={t:.3f} s")
        return out

    def between(self, since: Optional[float] = None, until: Optional[float] = None) -> list[TruthSample]:
        return [s for s in list(self.samples)
                if (since is None or s.t >= since) and (until is None or s.t <= until)]

    def distance_to(self, point: Point) -> float:
        """Distance [m] from the latest sample to ``point`` (NED)."""
        return self._need_latest().distance_to(point)

    def max_deviation(self, path: Sequence[Point], since: Optional[float] = None,
                      until: Optional[float] = None) -> float:
        """Largest distance [m] of any sample in [since, until] from the polyline ``path``."""
        window = self._window(since, until)
        return max(path_distance(s.pos, path) for s in window)

    @property
    def landed(self) -> bool:
        """The latest sample rests on the ground (within 5 cm, slower than 0.1 m/s)."""
        s = self.latest
        return bool(s and s.on_ground and s.speed < 0.1)

    def crash(self, since: Optional[float] = None) -> Optional[str]:
        """Why the flight counts as crashed (a touchdown faster than 1.5 m/s, or a tilt past
        60 degrees), or None."""
        prev = None
        for s in self._window(since, None, allow_empty=True):
            tilt = max(abs(s.roll), abs(s.pitch))
            if tilt > CRASH_TILT_RAD:
                return f"tilted {math.degrees(tilt):.0f} deg at t={s.t:.2f} s ({self._where(s)})"
            if prev is not None and not prev.on_ground and s.on_ground and prev.vd > CRASH_IMPACT_MPS:
                return f"hit the ground at {prev.vd:.1f} m/s at t={s.t:.2f} s ({self._where(s)})"
            prev = s
        return None

    @property
    def crashed(self) -> bool:
        return self.crash() is not None

    def summary(self) -> str:
        """One paragraph for a failure report: where the vehicle was and what it did."""
        s = self.latest
        kind = "truth" if self.ground_truth else "vehicle estimate (no ground truth)"
        if s is None:
            return f"{self.label} {kind}: no sample received"
        top = min(x.d for x in self.samples)
        crash = self.crash()
        return (f"{self.label} {kind} at sim t={s.t:.2f} s: {self._where(s)}, |v| {s.speed:.2f} m/s, "
                f"roll {math.degrees(s.roll):.1f} pitch {math.degrees(s.pitch):.1f} yaw "
                f"{math.degrees(s.yaw):.1f} deg; highest point D {top:.2f} m; "
                f"{'landed' if self.landed else 'on the ground' if s.on_ground else 'airborne'}; "
                f"crash: {crash or 'none'}; {len(self.samples)} samples")

    # ---- waits (sim time) ----------------------------------------------------------------

    def wait_until(self, predicate: Callable[[TruthSample], object], sim_timeout: float = 30.0,
                   what: str = "truth condition") -> TruthSample:
        """Until a sample from now on satisfies ``predicate(sample)``; every sample is checked
        in order. Fails after ``sim_timeout`` s of sim time (and by the wall-clock net)."""
        seen = len(self.samples)
        start = self.samples[seen - 1].t if seen else None
        net = SafetyNet(self.timing, what, sim_timeout, start)
        while True:
            new = self.samples[seen:]
            if len(new) == 0 and seen > len(self.samples):  # a restart cleared the series
                seen = 0
                continue
            seen += len(new)
            for s in new:
                if start is None:
                    start = s.t
                if predicate(s):
                    return s
                if s.t - start > sim_timeout:
                    raise SilTimeout(f"{what}: not within {sim_timeout:g} s of sim time "
                                     f"(t={s.t:.2f} s, {self._where(s)})")
            net.check(self.samples[-1].t if self.samples else None)
            self._idle()

    def wait_near(self, point: Point, tolerance: float, hold: float = 0.0, sim_timeout: float = 30.0,
                  what: Optional[str] = None) -> float:
        """Until the vehicle has stayed within ``tolerance`` m of ``point`` for ``hold`` s of
        sim time; returns the largest distance over that stay [m]."""
        point = tuple(float(x) for x in point)
        what = what or f"{self.label} within {tolerance:g} m of {_fmt(point)} for {hold:g} s"
        stay: list[TruthSample] = []
        closest = [math.inf]

        def settled(s: TruthSample) -> bool:
            err = s.distance_to(point)
            closest[0] = min(closest[0], err)
            if err >= tolerance:
                stay.clear()
                return False
            stay.append(s)
            return s.t - stay[0].t >= hold

        try:
            self.wait_until(settled, sim_timeout, what)
        except SilTimeout as e:
            raise SilTimeout(f"{e}; closest {closest[0]:.4f} m") from None
        return max(s.distance_to(point) for s in stay)

    def wait_landed(self, sim_timeout: float = 60.0) -> TruthSample:
        return self.wait_until(lambda s: s.on_ground and s.speed < 0.1, sim_timeout, f"{self.label} on the ground")

    def sleep(self, sim_seconds: float) -> TruthSample:
        """Let ``sim_seconds`` of sim time pass (the ground station keeps streaming)."""
        first = []

        def passed(s: TruthSample) -> bool:
            if not first:
                first.append(s.t)
            return s.t - first[0] >= sim_seconds

        return self.wait_until(passed, sim_seconds + 1.0, f"{sim_seconds:g} s of sim time")

    def _idle(self) -> None:
        if self._pump is not None:
            self._pump(SLICE_S)
        else:
            time.sleep(SLICE_S)

    # ---- assertions ------------------------------------------------------------------

    def _skip(self, what: str) -> bool:
        if self.ground_truth:
            return False
        warnings.warn(TruthSkipped(f"{what}: not checked, no ground truth from an external vehicle "
                                   "(--sil-connect); telemetry assertions still run"), stacklevel=3)
        return True

    def assert_near(self, point: Point, tolerance: float, what: Optional[str] = None) -> None:
        """The latest sample is within ``tolerance`` m of ``point``."""
        if self._skip("assert_near"):
            return
        s = self._need_latest()
        err = s.distance_to(point)
        assert err < tolerance, (f"{what or self.label}: {err:.3f} m from {_fmt(point)} at t={s.t:.2f} s "
                                 f"(tolerance {tolerance:g} m; at {self._where(s)})")

    def assert_reached(self, point: Point, tolerance: float, since: Optional[float] = None,
                       until: Optional[float] = None) -> float:
        """Some sample in [since, until] came within ``tolerance`` m of ``point``; the closest [m]."""
        if self._skip("assert_reached"):
            return math.nan
        window = self._window(since, until)
        best = min(window, key=lambda s: s.distance_to(point))
        err = best.distance_to(point)
        assert err < tolerance, (f"{self.label} never came within {tolerance:g} m of {_fmt(point)}: "
                                 f"closest {err:.3f} m at t={best.t:.2f} s")
        return err

    def assert_path(self, path: Sequence[Point], tolerance: float, since: Optional[float] = None,
                    until: Optional[float] = None) -> float:
        """No sample in [since, until] strays more than ``tolerance`` m from the polyline."""
        if self._skip("assert_path"):
            return math.nan
        window = self._window(since, until)
        worst = max(window, key=lambda s: path_distance(s.pos, path))
        dev = path_distance(worst.pos, path)
        assert dev <= tolerance, (f"{self.label} left the path by {dev:.3f} m at t={worst.t:.2f} s "
                                  f"({self._where(worst)}; tolerance {tolerance:g} m)")
        return dev

    def assert_inside(self, low: Point, high: Point, since: Optional[float] = None,
                      until: Optional[float] = None) -> None:
        """Every sample in [since, until] stays inside the NED box ``low`` .. ``high``."""
        if self._skip("assert_inside"):
            return
        for s in self._window(since, until):
            if not all(lo <= x <= hi for x, lo, hi in zip(s.pos, low, high)):
                raise AssertionError(f"{self.label} left the box {_fmt(low)} .. {_fmt(high)} at "
                                     f"t={s.t:.2f} s ({self._where(s)})")

    def assert_landed(self) -> None:
        if self._skip("assert_landed"):
            return
        s = self._need_latest()
        assert self.landed, f"{self.label} has not landed: {self._where(s)}, |v| {s.speed:.2f} m/s at t={s.t:.2f} s"

    def assert_not_crashed(self, since: Optional[float] = None) -> None:
        if self._skip("assert_not_crashed"):
            return
        reason = self.crash(since)
        assert reason is None, f"{self.label} crashed: {reason}"

    def assert_crashed(self, since: Optional[float] = None) -> str:
        if self._skip("assert_crashed"):
            return ""
        reason = self.crash(since)
        assert reason is not None, f"{self.label} did not crash (touchdowns gentle, never tilted past 60 deg)"
        return reason

    # ---- helpers ---------------------------------------------------------------------

    def _need_latest(self) -> TruthSample:
        s = self.latest
        if s is None:
            raise AssertionError(f"{self.label}: no truth sample received yet")
        return s

    def _window(self, since, until, allow_empty: bool = False) -> list[TruthSample]:
        window = self.between(since, until)
        if not window and not allow_empty:
            raise AssertionError(f"{self.label}: no truth sample between t={since} and t={until}")
        return window

    @staticmethod
    def _where(s: TruthSample) -> str:
        return f"N {s.n:.2f} E {s.e:.2f} D {s.d:.2f} m"


def _fmt(p: Iterable[float]) -> str:
    return "(" + ", ".join(f"{x:g}" for x in p) + ")"
