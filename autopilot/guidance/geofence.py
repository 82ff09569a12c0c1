"""Geofence shapes (mission type FENCE) and rally points (mission type RALLY), in the local frame.

What MAVSDK's ``geofence`` plugin and QGC's GeoFence editor upload: inclusion / exclusion
polygons (one item per vertex, ``param1`` = the vertex count) and circles (``param1`` = the
radius), plus an optional breach return point. :func:`fence_from_items` turns the items into
a :class:`Fence` of NWU shapes once, around the vehicle's geodetic origin; the failsafes then
test positions with :meth:`Fence.violation`, PX4's rule: **inside every inclusion shape and
outside every exclusion shape** (``geofence.cpp``: ``checksPass &=`` over all), on top of the
``GF_MAX_*`` cylinder. Points are tested in the horizontal plane (PNPOLY; a circle contains
what is strictly closer than its radius), as PX4 does; the shapes have no altitude.

:func:`screen` is PX4's check of a loaded fence (``Geofence::_updateFence``): **each shape on
its own** must allow home (and, in flight with a fence action, the vehicle's position); a
shape that does not is discarded with a critical text, the others stay enforced. So the
radius-0 inclusion circle MAVSDK's ``geofence.py`` example sends "if you don't want to set
the circular geofence" (it contains nothing) is accepted and discarded, and its polygon
enforced. ``docs/failsafes.md`` (geofence) explains the rule.

:func:`rally_from_items` turns RALLY items into NWU points RTL can land at
(:meth:`autopilot.guidance.commander.Commander` chooses by ``RTL_TYPE``).

Pure: items are anything with MISSION_ITEM_INT's fields (``command``, ``frame``, ``param1``,
``x``/``y`` in 1e7 degrees, ``z``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sil_contract import frames

FENCE_RETURN_POINT = 5000
FENCE_POLYGON_INCLUSION = 5001
FENCE_POLYGON_EXCLUSION = 5002
FENCE_CIRCLE_INCLUSION = 5003
FENCE_CIRCLE_EXCLUSION = 5004
RALLY_POINT = 5100
FENCE_COMMANDS = {FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION,
                  FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION}
RALLY_COMMANDS = {RALLY_POINT}
F_GLOBAL, F_GLOBAL_REL, F_GLOBAL_INT, F_GLOBAL_REL_INT = 0, 3, 5, 6
GEO_FRAMES = {F_GLOBAL, F_GLOBAL_REL, F_GLOBAL_INT, F_GLOBAL_REL_INT}


class FenceError(ValueError):
    """A fence or rally list refused: ``param`` names the offending field (1 = param1, 5 = x,
    6 = y, 0 = the command or frame), ``seq`` the item; the message is the STATUSTEXT."""

    def __init__(self, seq: int, param: int, text: str):
        super().__init__(text)
        self.seq, self.param = seq, param


@dataclass(frozen=True)
class Polygon:
    inclusion: bool
    vertices: tuple  # ((x, y), ...) NWU [m]

    def contains(self, x: float, y: float) -> bool:
        """PNPOLY (W. R. Franklin): a point on no edge is inside iff a ray crosses an odd count."""
        inside, v = False, self.vertices
        j = len(v) - 1
        for i in range(len(v)):
            xi, yi = v[i]
            xj, yj = v[j]
            if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
                inside = not inside
            j = i
        return inside


@dataclass(frozen=True)
class Circle:
    inclusion: bool
    centre: tuple  # (x, y) NWU [m]
    radius: float  # [m]

    def contains(self, x: float, y: float) -> bool:
        """Strictly closer than the radius (PX4's ``d^2 < r^2``): radius 0 contains nothing."""
        return math.hypot(x - self.centre[0], y - self.centre[1]) < self.radius


@dataclass(frozen=True)
class Fence:
    """The uploaded shapes; an empty fence allows everything."""

    polygons: tuple = ()
    circles: tuple = ()
    return_point: tuple | None = None  # (x, y) NWU, stored as PX4 stores it (and not flown)

    @property
    def empty(self) -> bool:
        return not self.polygons and not self.circles

    def shapes(self):
        """(name, shape) of every shape, polygons first: "inclusion circle 1" names the first
        circle (counted among all circles), as :meth:`violation` does."""
        for kind, shapes in (("polygon", self.polygons), ("circle", self.circles)):
            for i, s in enumerate(shapes):
                yield f"{'inclusion' if s.inclusion else 'exclusion'} {kind} {i + 1}", s

    def violation(self, x: float, y: float) -> str | None:
        """Why (x, y) NWU is outside the fence, or None (inside every inclusion, outside
        every exclusion)."""
        for name, s in self.shapes():
            if not allows(s, x, y):
                return f"{'outside' if s.inclusion else 'inside'} {name}"
        return None


def allows(shape, x: float, y: float) -> bool:
    """(x, y) NWU passes one shape: inside an inclusion, outside an exclusion."""
    return shape.contains(x, y) == shape.inclusion


HOME_TEXT = "Geofence invalid, doesn't contain Home position"
POSITION_TEXT = "Geofence invalid, doesn't contain current vehicle position"


def screen(fence: Fence, home: tuple | None, pos: tuple | None = None) -> tuple:
    """The shapes of ``fence`` to enforce, and the critical texts of those discarded:
    (:class:`Fence`, (text, ...)). PX4's ``_updateFence``: each shape on its own must allow
    ``home`` (NWU; None: home unknown, not checked) and ``pos`` (the vehicle's position, given
    only in flight with a fence action; None: not checked); a shape failing either is
    discarded (both texts when it fails both), the others kept. The return point stays."""
    kept, texts = [], []
    for name, s in fence.shapes():
        failed = [text for point, text in ((home, HOME_TEXT), (pos, POSITION_TEXT))
                  if point is not None and not allows(s, point[0], point[1])]
        texts += [f"{text} ({name} discarded)" for text in failed]
        if not failed:
            kept.append(s)
    polygons = tuple(s for s in kept if isinstance(s, Polygon))
    circles = tuple(s for s in kept if isinstance(s, Circle))
    return Fence(polygons, circles, fence.return_point), tuple(texts)


def _xy(item, origin: tuple) -> tuple:
    n, e, _ = frames.geodetic_to_ned(origin, item.x * 1e-7, item.y * 1e-7, origin[2])
    x, y, _ = frames.ned_to_nwu((n, e, 0.0))
    return (x, y)


def check_geo(item, kind: str) -> None:
    """Frame and latitude/longitude of one fence or rally item (MISSION_ACK on failure)."""
    if item.frame not in GEO_FRAMES:
        raise FenceError(item.seq, 0, f"{kind} item {item.seq}: frame {item.frame} unsupported")
    if not -90e7 <= item.x <= 90e7:
        raise FenceError(item.seq, 5, f"{kind} item {item.seq}: latitude out of range")
    if not -180e7 <= item.y <= 180e7:
        raise FenceError(item.seq, 6, f"{kind} item {item.seq}: longitude out of range")


def fence_from_items(items: list, origin: tuple) -> Fence:
    """The fence for a complete list of FENCE items; :class:`FenceError` if it is malformed
    (PX4 refuses polygons of fewer than 3 vertices; a polygon must be whole and consistent; a
    radius must be a number >= 0). A radius of 0 is accepted, as PX4 takes ``param1`` as it
    comes: such a circle contains nothing, and :func:`screen` discards an inclusion one."""
    polygons, circles, ret = [], [], None
    i = 0
    while i < len(items):
        it = items[i]
        c = it.command
        if c not in FENCE_COMMANDS:
            raise FenceError(it.seq, 0, f"Fence item {it.seq}: command {c} is not a fence item")
        check_geo(it, "Fence")
        if c == FENCE_RETURN_POINT:
            ret = _xy(it, origin)
            i += 1
        elif c in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
            r = it.param1
            if not (math.isfinite(r) and r >= 0):
                raise FenceError(it.seq, 1, f"Fence item {it.seq}: circle radius {r} must be >= 0")
            circles.append(Circle(c == FENCE_CIRCLE_INCLUSION, _xy(it, origin), float(r)))
            i += 1
        else:
            n = int(it.param1) if math.isfinite(it.param1) and it.param1 == int(it.param1) else 0
            if n < 3:
                raise FenceError(it.seq, 1, f"Fence item {it.seq}: polygon of {it.param1:g} vertices "
                                 "(at least 3)")
            group = items[i:i + n]
            if len(group) < n or any(g.command != c or g.param1 != it.param1 for g in group):
                raise FenceError(it.seq, 1, f"Fence item {it.seq}: polygon of {n} vertices is "
                                 "incomplete")
            for g in group:
                check_geo(g, "Fence")
            polygons.append(Polygon(c == FENCE_POLYGON_INCLUSION, tuple(_xy(g, origin) for g in group)))
            i += n
    return Fence(tuple(polygons), tuple(circles), ret)


def rally_from_items(items: list, origin: tuple) -> tuple:
    """Rally points ((x, y), ...) NWU for a complete list of RALLY items (:class:`FenceError`
    for anything else). Their altitude is not used: the ground is flat at home's altitude
    here, so RTL lands at the point's x/y from its return altitude."""
    out = []
    for it in items:
        if it.command not in RALLY_COMMANDS:
            raise FenceError(it.seq, 0, f"Rally item {it.seq}: command {it.command} is not a rally point")
        check_geo(it, "Rally")
        out.append(_xy(it, origin))
    return tuple(out)
