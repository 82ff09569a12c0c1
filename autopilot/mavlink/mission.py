"""Missions: items, the MAVLink mission protocol (INT), and persistence.

Protocol (mavlink-devguide services/mission.md, as PX4 serves it):

- upload: MISSION_COUNT -> we request each item with MISSION_REQUEST_INT -> MISSION_ITEM_INT
  (legacy MISSION_ITEM accepted too) -> MISSION_ACK. A missing item is re-requested after
  :data:`TIMEOUT`, at most :data:`RETRIES` times, then the upload is abandoned with an error
  ACK. The received items replace the mission only when the last one arrives valid: an
  interrupted or refused upload leaves the previous mission flying and on disk.
- download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT (or legacy
  MISSION_REQUEST, answered with MISSION_ITEM_INT too) -> MISSION_ITEM_INT -> client's ACK.
- MISSION_CLEAR_ALL (acked), MISSION_SET_CURRENT (answered by MISSION_CURRENT).
- three lists, one per ``mission_type``: MISSION (0), FENCE (1: polygons, circles, return
  point), RALLY (2: rally points), each uploaded, downloaded, cleared and saved on its own
  (``mission.json``, ``fence.json``, ``rally.json`` side by side); MISSION_CLEAR_ALL with
  type ALL (255) clears the three. Fence and rally lists are checked whole
  (:mod:`autopilot.guidance.geofence`) when the last item arrives; fence or rally commands
  inside a MISSION upload are refused (as PX4 refuses them).

Timeouts run on the vehicle's clock *and* the wall clock: one expires when both have passed.
A client answers at wall-clock speed while ``--speed 0`` may run sim time 20x faster than
that, and a paused simulator must not abandon an upload either.

Items are kept as received (raw MAVLink fields, so a download returns them unchanged) and
converted to :class:`~autopilot.guidance.navigator.NavItem` in the local frame by :func:`to_nav`.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from autopilot.guidance import geofence as gf
from autopilot.guidance import navigator as nv
from autopilot.persist import atomic_write_json
from sil_contract import frames
from sil_contract.mavudp import mavlink

log = logging.getLogger("autopilot.mavlink.mission")

TIMEOUT = 1.5  # s without the requested item before re-requesting it
RETRIES = 5  # re-requests before the upload is abandoned
MAX_ITEMS = 1000

F_GLOBAL, F_LOCAL_NED, F_MISSION, F_GLOBAL_REL = 0, 1, 2, 3
F_GLOBAL_INT, F_GLOBAL_REL_INT = 5, 6
_GLOBAL_FRAMES = {F_GLOBAL, F_GLOBAL_INT, F_GLOBAL_REL, F_GLOBAL_REL_INT}
_RELATIVE_FRAMES = {F_GLOBAL_REL, F_GLOBAL_REL_INT}
_POSITION_COMMANDS = {nv.NAV_WAYPOINT, nv.NAV_LOITER_TIME, nv.NAV_LAND, nv.NAV_TAKEOFF,
                      nv.DO_SET_ROI_LOCATION}


@dataclass(frozen=True)
class MissionItem:
    """MISSION_ITEM_INT's fields (x, y: lat/lon 1e7 in global frames, metres 1e4 in local)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    @staticmethod
    def from_msg(msg) -> "MissionItem":
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM":  # legacy float form
            scale = 1e7 if msg.frame in _GLOBAL_FRAMES else 1e4
            x = int(round(x * scale)) if math.isfinite(x) else 0
            y = int(round(y * scale)) if math.isfinite(y) else 0
        return MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue,
                           msg.param1, msg.param2, msg.param3, msg.param4, int(x), int(y), msg.z)


class MissionError(ValueError):
    def __init__(self, result: int, text: str):
        super().__init__(text)
        self.result = result  # MAV_MISSION_RESULT


MISSION, FENCE, RALLY = (mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_FENCE,
                         mavlink.MAV_MISSION_TYPE_RALLY)
TYPES = (MISSION, FENCE, RALLY)
TYPE_NAMES = {MISSION: "Mission", FENCE: "Fence", RALLY: "Rally"}
_FENCE_PARAM_RESULT = {0: mavlink.MAV_MISSION_UNSUPPORTED, 1: mavlink.MAV_MISSION_INVALID_PARAM1,
                       5: mavlink.MAV_MISSION_INVALID_PARAM5_X, 6: mavlink.MAV_MISSION_INVALID_PARAM6_Y}


def check_item(item: MissionItem, mission_type: int = MISSION) -> None:
    """Refuse what cannot be flown or stored (unsupported commands are fine: skipped)."""
    if mission_type != MISSION:
        allowed = gf.FENCE_COMMANDS if mission_type == FENCE else gf.RALLY_COMMANDS
        if item.command not in allowed:
            raise MissionError(mavlink.MAV_MISSION_UNSUPPORTED,
                               f"{TYPE_NAMES[mission_type]} item {item.seq}: command {item.command} "
                               "does not belong in this list")
        try:
            gf.check_geo(item, TYPE_NAMES[mission_type])
        except gf.FenceError as e:
            result = mavlink.MAV_MISSION_UNSUPPORTED_FRAME if e.param == 0 else _FENCE_PARAM_RESULT[e.param]
            raise MissionError(result, str(e)) from None
        return
    if item.command in gf.FENCE_COMMANDS | gf.RALLY_COMMANDS:
        raise MissionError(mavlink.MAV_MISSION_UNSUPPORTED,
                           f"Mission item {item.seq}: fence/rally command {item.command} in a mission")
    if item.command in _POSITION_COMMANDS and item.frame not in _GLOBAL_FRAMES | {F_LOCAL_NED}:
        raise MissionError(mavlink.MAV_MISSION_UNSUPPORTED_FRAME,
                           f"Mission item {item.seq}: frame {item.frame} unsupported")
    if item.command in _POSITION_COMMANDS and item.frame in _GLOBAL_FRAMES:
        if not (-90e7 <= item.x <= 90e7):
            raise MissionError(mavlink.MAV_MISSION_INVALID_PARAM5_X,
                               f"Mission item {item.seq}: latitude out of range")
        if not (-180e7 <= item.y <= 180e7):
            raise MissionError(mavlink.MAV_MISSION_INVALID_PARAM6_Y,
                               f"Mission item {item.seq}: longitude out of range")
    if item.command in (nv.NAV_WAYPOINT, nv.NAV_LOITER_TIME, nv.NAV_TAKEOFF) \
            and not (math.isfinite(item.z) and abs(item.z) < 1e5):
        raise MissionError(mavlink.MAV_MISSION_INVALID_PARAM7,
                           f"Mission item {item.seq}: altitude invalid")


def to_nav(item: MissionItem, home_geo: tuple) -> nv.NavItem:
    """The item in the local NWU frame; home_geo = (lat, lon, alt AMSL) of the local origin."""
    c = item.command
    x = y = z = None
    rel = item.frame in _RELATIVE_FRAMES
    if c in _POSITION_COMMANDS:
        if item.frame in _GLOBAL_FRAMES:
            if item.x != 0 or item.y != 0:  # 0/0: "here" (QGC's takeoff and land items)
                ned = frames.geodetic_to_ned(home_geo, item.x * 1e-7, item.y * 1e-7, home_geo[2])
                x, y, _ = frames.ned_to_nwu(ned)
            if math.isfinite(item.z):
                z = item.z if rel else item.z - home_geo[2]
        elif item.frame == F_LOCAL_NED:
            x, y, zz = frames.ned_to_nwu((item.x * 1e-4, item.y * 1e-4, item.z))
            z = zz if math.isfinite(item.z) else None
        if c == nv.NAV_TAKEOFF:
            x = y = None  # climb where the vehicle is
        if c == nv.NAV_LAND:
            z = None
    if c == nv.DO_SET_ROI_WPNEXT_OFFSET:
        z = item.z  # param7: the yaw offset [deg], carried as is
    return nv.NavItem(item.seq, c, x, y, z, rel, item.param1, item.param2, item.param3,
                      item.param4)


# --- persistence ---------------------------------------------------------------------------

def save(path: Path | None, items: list[MissionItem]) -> None:
    if path is None:
        return
    atomic_write_json(path, {"format": "sil-quad mission 1", "items": [asdict(it) for it in items]})


def load(path: Path | None, mission_type: int = MISSION) -> tuple[list[MissionItem], str | None]:
    """(items, warning): a missing file is an empty list, a bad one too (with a warning)."""
    if path is None or not Path(path).exists():
        return [], None
    try:
        data = json.loads(Path(path).read_text())
        names = {f.name for f in fields(MissionItem)}
        items = [MissionItem(**{k: d[k] for k in names}) for d in data["items"]]
        for i, it in enumerate(items):
            if it.seq != i:
                raise ValueError(f"item {i} has seq {it.seq}")
            check_item(it, mission_type)
        return items, None
    except (OSError, ValueError, KeyError, TypeError) as e:
        return [], f"{TYPE_NAMES[mission_type].lower()} file {path} unreadable ({e}): empty"


def side_path(path: Path | None, mission_type: int) -> Path | None:
    """Where the list of ``mission_type`` is saved, next to the mission file."""
    if path is None or mission_type == MISSION:
        return path
    return Path(path).with_name({FENCE: "fence.json", RALLY: "rally.json"}[mission_type])


# --- upload state machine -------------------------------------------------------------------

class Upload:
    """One upload in progress from one client (pure: returns what to send)."""

    def __init__(self, count: int, mission_type: int, partner: tuple, t: float, wall: float):
        self.count = count
        self.mission_type = mission_type
        self.partner = partner  # (sysid, compid) of the uploading client
        self.items: list[MissionItem] = []
        self.retries = 0
        self._t, self._wall = t, wall  # when the last request went out

    @property
    def next_seq(self) -> int:
        return len(self.items)

    def requested(self, t: float, wall: float) -> None:
        self._t, self._wall = t, wall

    def on_item(self, item: MissionItem) -> str:
        """'request' (ask for next_seq), 'done', or 'ignore'; MissionError refuses the upload."""
        if item.seq != self.next_seq:
            return "request" if item.seq > self.next_seq else "ignore"  # gap / duplicate
        check_item(item, self.mission_type)
        self.items.append(item)
        self.retries = 0
        return "done" if len(self.items) == self.count else "request"

    def expired(self, t: float, wall: float) -> bool:
        return t - self._t > TIMEOUT and wall - self._wall > TIMEOUT


class MissionService:
    """The mission protocol on the vehicle's links; what is flown is the commander's (the
    mission, the fence, the rally points)."""

    def __init__(self, commander, home_geo: tuple, path: Path | None = None, sysid: int = 1,
                 statustext=None):
        self.cmd = commander
        self.home_geo = home_geo
        self.path = Path(path) if path else None
        self.sysid = sysid
        self.lists: dict[int, list[MissionItem]] = {t: [] for t in TYPES}
        self.upload: Upload | None = None
        self._upload_link = None  # (link, addr) of the upload in progress
        self.statustext = statustext or (lambda link, text, sev: None)
        for t in TYPES:
            items, warning = load(side_path(self.path, t), t)
            if warning:
                log.warning("%s", warning)
            try:
                self._set(t, items, persist=False)
            except MissionError as e:
                log.warning("%s file: %s: empty", TYPE_NAMES[t], e)
                self._set(t, [], persist=False)

    @property
    def items(self) -> list[MissionItem]:
        """The mission (type MISSION)."""
        return self.lists[MISSION]

    def _convert(self, mission_type: int, items: list[MissionItem]):
        """What the commander flies for a complete list; MissionError if it is malformed."""
        if mission_type == MISSION:
            return [to_nav(it, self.home_geo) for it in items]
        try:
            if mission_type == FENCE:
                return gf.fence_from_items(items, self.home_geo)
            return gf.rally_from_items(items, self.home_geo)
        except gf.FenceError as e:
            raise MissionError(_FENCE_PARAM_RESULT[e.param], str(e)) from None

    def _set(self, mission_type: int, items: list[MissionItem], persist: bool = True) -> None:
        flown = self._convert(mission_type, items)  # first: a malformed list changes nothing
        if persist:
            save(side_path(self.path, mission_type), items)  # then: a failed write keeps the old list
        self.lists[mission_type] = items
        if mission_type == MISSION:
            self.cmd.mission_changed(flown)
        elif mission_type == FENCE:
            self.cmd.set_geofence(flown)
        else:
            self.cmd.set_rally(flown)

    def _ack(self, link, addr, target: tuple, result: int, mission_type: int) -> None:
        link.send(link.mav.mission_ack_encode(target[0], target[1], result, mission_type), to=addr)

    def _request(self, link, addr, up: Upload, t: float, wall: float) -> None:
        link.send(link.mav.mission_request_int_encode(up.partner[0], up.partner[1], up.next_seq,
                                                      up.mission_type), to=addr)
        up.requested(t, wall)

    def handle(self, msg, link, addr, t: float, wall: float) -> None:
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", 0)
        if kind == "MISSION_CLEAR_ALL":
            self._clear(link, addr, src, mtype)
            return
        if kind == "MISSION_SET_CURRENT":
            self.set_current(msg.seq, link)
            return
        if kind == "MISSION_ACK":  # a client's ACK ends its download: nothing to do
            return
        if mtype not in TYPES:
            self.statustext(link, f"Mission type {mtype} unknown", mavlink.MAV_SEVERITY_WARNING)
            self._ack(link, addr, src, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if kind == "MISSION_COUNT":
            self._on_count(msg, link, addr, src, mtype, t, wall)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(msg, link, addr, src, mtype, t, wall)
        elif kind == "MISSION_REQUEST_LIST":
            link.send(link.mav.mission_count_encode(src[0], src[1], len(self.lists[mtype]), mtype), to=addr)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(msg, link, addr, src, mtype)

    def _clear(self, link, addr, src, mtype) -> None:
        types = TYPES if mtype == mavlink.MAV_MISSION_TYPE_ALL else (mtype,) if mtype in TYPES else ()
        if not types:
            self._ack(link, addr, src, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        try:
            for t in types:
                self._set(t, [])
        except OSError as e:
            log.error("cannot save the cleared list: %s", e)
            self._ack(link, addr, src, mavlink.MAV_MISSION_ERROR, mtype)
            return
        what = "Mission, fence and rally" if len(types) > 1 else TYPE_NAMES[types[0]]
        self.statustext(link, f"{what} cleared", mavlink.MAV_SEVERITY_INFO)
        self._ack(link, addr, src, mavlink.MAV_MISSION_ACCEPTED, mtype)

    def set_current(self, seq: int, link) -> bool:
        if not self.cmd.set_mission_current(seq):  # MISSION_CURRENT answers, unchanged
            self.statustext(link, f"Mission set current {seq} refused: {len(self.items)} items",
                            mavlink.MAV_SEVERITY_WARNING)
            return False
        return True

    def _on_count(self, msg, link, addr, src, mtype, t, wall) -> None:
        count = msg.count
        if count == 0:
            self.upload = None
            self._set(mtype, [])
            self._ack(link, addr, src, mavlink.MAV_MISSION_ACCEPTED, mtype)
            return
        if count > MAX_ITEMS:
            self.statustext(link, f"{TYPE_NAMES[mtype]} refused: {count} items, at most {MAX_ITEMS}",
                            mavlink.MAV_SEVERITY_WARNING)
            self._ack(link, addr, src, mavlink.MAV_MISSION_NO_SPACE, mtype)
            return
        # a new count (also a retransmitted one) restarts the transfer, as PX4 does
        self.upload = Upload(count, mtype, src, t, wall)
        self._upload_link = (link, addr)
        self._request(link, addr, self.upload, t, wall)

    def _on_item(self, msg, link, addr, src, mtype, t, wall) -> None:
        up = self.upload
        if up is None or src != up.partner or mtype != up.mission_type:
            done = self.lists[mtype]
            if done and msg.seq == len(done) - 1:  # our final ACK was lost: ack that list again
                self._ack(link, addr, src, mavlink.MAV_MISSION_ACCEPTED, mtype)
            return
        try:
            result = up.on_item(MissionItem.from_msg(msg))
            if result == "done":
                self.upload = None
                self._set(up.mission_type, up.items)
        except MissionError as e:
            self.upload = None
            self.statustext(link, str(e), mavlink.MAV_SEVERITY_WARNING)
            self._ack(link, addr, src, e.result, up.mission_type)
            return
        except OSError as e:
            self.statustext(link, f"{TYPE_NAMES[up.mission_type]} refused: cannot save it",
                            mavlink.MAV_SEVERITY_ERROR)
            log.error("cannot save the %s: %s", TYPE_NAMES[up.mission_type].lower(), e)
            self._ack(link, addr, src, mavlink.MAV_MISSION_ERROR, up.mission_type)
            return
        if result == "request":
            self._request(link, addr, up, t, wall)
        elif result == "done":
            self._ack(link, addr, src, mavlink.MAV_MISSION_ACCEPTED, up.mission_type)
            text = f"{TYPE_NAMES[up.mission_type]} accepted: {len(up.items)} items"
            if up.mission_type == MISSION:
                skipped = sorted({it.command for it in up.items if it.command not in nv.SUPPORTED})
                if skipped:
                    text += f", skips cmd {','.join(map(str, skipped))}"
            self.statustext(link, text, mavlink.MAV_SEVERITY_INFO)

    def _on_request(self, msg, link, addr, src, mtype) -> None:
        seq = msg.seq
        items = self.lists[mtype]
        if not 0 <= seq < len(items):
            self._ack(link, addr, src, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        it = items[seq]
        current = 1 if mtype == MISSION and seq == self.cmd.nav.current else 0
        link.send(link.mav.mission_item_int_encode(
            src[0], src[1], seq, it.frame, it.command, current, it.autocontinue, it.param1,
            it.param2, it.param3, it.param4, it.x, it.y, it.z, mtype), to=addr)

    def tick(self, t: float, wall: float) -> None:
        """Re-request a missing item, or abandon the upload (previous list kept)."""
        up = self.upload
        if up is None or not up.expired(t, wall):
            return
        link, addr = self._upload_link
        if up.retries >= RETRIES:
            self.upload = None
            self.statustext(link, f"{TYPE_NAMES[up.mission_type]} upload timed out at item "
                            f"{up.next_seq}: old {TYPE_NAMES[up.mission_type].lower()} kept", mavlink.MAV_SEVERITY_WARNING)
            self._ack(link, addr, up.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
            return
        up.retries += 1
        self._request(link, addr, up, t, wall)
