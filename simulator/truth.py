"""The simulator's MAVLink ground-truth stream (docs/lockstep.md "Data flow").

HEARTBEAT (same sysid as the vehicle, a non-autopilot component id, MAV_AUTOPILOT_INVALID),
ATTITUDE and LOCAL_POSITION_NED in NED/FRD with ``time_boot_ms`` in sim time, so tests and
observers judge the flight independently of what the autopilot says about itself; and
ACTUATOR_OUTPUT_STATUS with the rotor speeds acting [rad/s] (``time_usec`` in sim time), so
the lab measures motor saturation from the simulator's side. The same truth also goes to
Zenoh observers (``sil/<id>/truth``, :class:`ZenohTruth`), for ``sil view``.
"""

from __future__ import annotations

from sil_contract.bus.observers import TruthSample
from sil_contract.frames import state_to_mavlink
from sil_contract.mavudp import MavUdpLink, mavlink
from sil_contract.schedule import Periodic

TRUTH_COMPID = mavlink.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY  # 197: an odometry source, not compid 1


class TruthStream:
    """Sends truth at ``rate`` Hz of sim time and a heartbeat at 1 Hz of sim time."""

    def __init__(self, link: MavUdpLink, rate: float = 50.0):
        self.link = link
        self._stream = Periodic.from_rate(rate)
        self._heartbeat = Periodic(1.0)
        self.last_t = -1.0  # sim time of the last sample sent (-1: none yet)

    def heartbeat(self) -> None:
        self.link.send(self.link.mav.heartbeat_encode(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE))

    def update(self, t: float, X: tuple, w: tuple | None = None) -> None:
        """Call once per control period with sim time ``t`` [s], the paper state, rotor speeds."""
        if self._heartbeat.due(t):
            self.heartbeat()
        if not self._stream.due(t):
            return
        self.last_t = t
        ms = int(round(t * 1000.0)) & 0xFFFFFFFF
        pos, vel, att, rates = state_to_mavlink(X)
        link = self.link
        mav = link.mav
        link.queue(mav.attitude_encode(ms, att[0], att[1], att[2], rates[0], rates[1], rates[2]))
        link.queue(mav.local_position_ned_encode(ms, pos[0], pos[1], pos[2], vel[0], vel[1], vel[2]))
        if w is not None:
            link.queue(mav.actuator_output_status_encode(int(round(t * 1e6)), 4, list(w) + [0.0] * 28))
        link.flush()  # one datagram per sample


class ZenohTruth:
    """The true state for observers on Zenoh ``sil/<id>/truth`` (``sil view``), at ``rate``
    Hz of sim time: a :class:`~sil_contract.bus.observers.TruthSample` per due control period.

    Off the lockstep path: the publisher drops under congestion
    (``sil_contract.bus.link.observer_publisher``),
    and with no subscriber a put costs about a microsecond. Called right after the state
    sample is published, so it overlaps with the autopilot's control step.
    """

    def __init__(self, publisher, rate: float = 50.0):
        self.publisher = publisher
        self._due = Periodic.from_rate(rate)

    def update(self, seq: int, t: float, X: tuple, w: tuple, landed: bool, battery: tuple) -> None:
        if self._due.due(t):
            self.publisher.put(TruthSample(seq, t, X, w, landed, battery).encode())
