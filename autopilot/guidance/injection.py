"""Failure injection (MAV_CMD_INJECT_FAILURE, MAVSDK's ``failure`` plugin), gated by SYS_FAILURE_EN.

What is injected where (PX4 splits the units over its modules; here one table):

| unit (FAILURE_UNIT) | types | effect |
|---|---|---|
| SYSTEM_MOTOR (101) | OK, OFF, STUCK, WRONG | the simulator's rotor: no thrust / speed frozen / thrust and torque times ``SIL_FI_MOT_EFF``; instance 0 = all, 1..4 = the paper's rotor 1..4 |
| SENSOR_GYRO (0), SENSOR_ACCEL (1), SENSOR_MAG (2), SENSOR_BARO (3), SENSOR_GPS (4) | OK, OFF, STUCK, GARBAGE, WRONG, SLOW, DELAYED, INTERMITTENT | the simulator's sensor model (``--estimator ekf``): no samples (GPS: no fix) / frozen / noise / an offset (GPS: ``SIL_FI_GPS_OFS`` m north) / a fifth of the rate / 0.5 s more latency / half the samples dropped (docs/sensors.md "Failure injection") |
| SYSTEM_BATTERY (100) | OK, OFF | empty (remaining 0); instance 0 only, as PX4 |
| SYSTEM_RC_SIGNAL (104) | OK, OFF | the autopilot drops MANUAL_CONTROL (an extension) |
| SYSTEM_MAVLINK_SIGNAL (105) | OK, OFF | the autopilot ignores GCS HEARTBEATs (an extension) |

With ``--estimator truth`` the sample is a state standing for an estimator's output, and the
GPS, gyro, mag and baro faults OFF / STUCK / GARBAGE / WRONG corrupt the matching entries of
it instead (horizontal position, Euler rates, heading, altitude: :class:`simulator.faults.SensorFaults`);
the other types and the accelerometer have nothing to act on there. Plant and sensor faults travel to the simulator as one table
(:class:`sil_contract.bus.wire.FaultCommand`, Zenoh ``sil/<id>/faults``); the autopilot knows what
it injected (as PX4 knows a motor failure from ESC telemetry) and its failsafes react
(:mod:`autopilot.guidance.failsafe`). Pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.params.spec import param
from sil_contract.bus import wire

GYRO, ACCEL, MAG, BARO, GPS, FLOW, VIO, DISTANCE, AIRSPEED = 0, 1, 2, 3, 4, 5, 6, 7, 8
BATTERY, MOTOR, SERVO, AVOIDANCE, RC_SIGNAL, MAVLINK_SIGNAL = 100, 101, 102, 103, 104, 105
OK, OFF, STUCK, GARBAGE, WRONG, SLOW, DELAYED, INTERMITTENT = 0, 1, 2, 3, 4, 5, 6, 7
UNIT_NAMES = {GYRO: "gyro", ACCEL: "accel", MAG: "mag", BARO: "baro", GPS: "GPS", FLOW: "optical flow",
              VIO: "VIO", DISTANCE: "distance sensor", AIRSPEED: "airspeed", BATTERY: "battery",
              MOTOR: "motor", SERVO: "servo", AVOIDANCE: "avoidance", RC_SIGNAL: "RC signal",
              MAVLINK_SIGNAL: "MAVLink signal"}
TYPE_NAMES = {OK: "ok", OFF: "off", STUCK: "stuck", GARBAGE: "garbage", WRONG: "wrong", SLOW: "slow",
              DELAYED: "delayed", INTERMITTENT: "intermittent"}
SENSOR_TYPES = frozenset(TYPE_NAMES)  # every FAILURE_TYPE, as PX4's simulated sensors take them
SENSORS = (GYRO, ACCEL, MAG, BARO, GPS)
SUPPORTED = {MOTOR: {OK, OFF, STUCK, WRONG}, **{u: SENSOR_TYPES for u in SENSORS}, BATTERY: {OK, OFF},
             RC_SIGNAL: {OK, OFF}, MAVLINK_SIGNAL: {OK, OFF}}
PLANT_UNITS = {MOTOR, *SENSORS, BATTERY}  # need the simulator
RESEND = 1.0  # wall seconds between repeats of the table


class InjectionError(Exception):
    """An injection refused; ``kind`` is "denied", "unsupported" or "later" (the MAV_RESULT)."""

    def __init__(self, kind: str, text: str):
        super().__init__(text)
        self.kind = kind


@dataclass(frozen=True)
class InjectionSettings:
    enabled: int = param("SYS_FAILURE_EN", 0, 0, 1, "", "failure injection (MAV_CMD_INJECT_FAILURE) "
                         "allowed: 0 no (PX4's default), 1 yes", integer=True)
    motor_efficiency: float = param("SIL_FI_MOT_EFF", 0.5, 0.0, 1.0, "", "a motor injected WRONG "
                                    "keeps this fraction of its thrust and torque")
    gps_offset: float = param("SIL_FI_GPS_OFS", 5.0, -1000.0, 1000.0, "m", "a GPS injected WRONG "
                              "reports the position this far north")


class Injection:
    """The injected failures of one vehicle, and the table the simulator gets."""

    def __init__(self) -> None:
        self.motors = [(OK, 1.0)] * 4
        self.sensors = {u: (OK, 0.0) for u in SENSORS}  # per sensor unit: (FAILURE_TYPE, value)
        self.battery = OK
        self.rc_off = False  # MANUAL_CONTROL dropped
        self.mavlink_off = False  # GCS heartbeats ignored
        self.seq = 0
        self._sent_wall: float | None = None
        self._dirty = True  # changed since the last send (at start: tell a simulator that
        #                     kept an earlier autopilot's faults that there are none now)

    def inject(self, unit: int, kind: int, instance: int, settings: InjectionSettings,
               state_live: bool) -> str:
        """Apply one MAV_CMD_INJECT_FAILURE; the event text. :class:`InjectionError` refuses."""
        name = UNIT_NAMES.get(unit, f"unit {unit}")
        if not settings.enabled:
            raise InjectionError("denied", "Failure injection disabled (SYS_FAILURE_EN)")
        if unit not in SUPPORTED or kind not in SUPPORTED[unit]:
            raise InjectionError("unsupported", f"Failure injection: {name} "
                                 f"{TYPE_NAMES.get(kind, kind)} unsupported")
        if unit == MOTOR and not 0 <= instance <= 4:
            raise InjectionError("unsupported", f"Failure injection: no motor {instance}")
        if unit != MOTOR and instance != 0 and not (unit in SENSORS and instance == 1):
            raise InjectionError("unsupported", f"Failure injection: no {name} instance {instance}")
        if unit in PLANT_UNITS and not state_live:
            raise InjectionError("later", "Failure injection: no simulator")
        if unit == MOTOR:
            value = {OK: 1.0, OFF: 0.0, STUCK: 1.0, WRONG: settings.motor_efficiency}[kind]
            for i in range(4) if instance == 0 else (instance - 1,):
                self.motors[i] = (kind, value)
        elif unit in SENSORS:  # value 0: the simulator's default for the type (docs/sensors.md)
            self.sensors[unit] = (kind, settings.gps_offset if unit == GPS and kind == WRONG else 0.0)
        elif unit == BATTERY:
            self.battery = kind
        elif unit == RC_SIGNAL:
            self.rc_off = kind == OFF
        elif unit == MAVLINK_SIGNAL:
            self.mavlink_off = kind == OFF
        if unit in PLANT_UNITS:
            self.seq += 1
            self._dirty = True
        which = "" if unit != MOTOR else (" (all)" if instance == 0 else f" {instance}")
        return f"Injected: {name}{which} {TYPE_NAMES[kind]}"

    @property
    def motor_failed(self) -> bool:
        return any(m != OK for m, _ in self.motors)

    def table(self) -> wire.FaultCommand:
        s = self.sensors
        return wire.FaultCommand(self.seq, tuple(self.motors), s[GPS], s[GYRO], s[MAG], s[BARO], 1.0,
                                 self.battery, s[ACCEL])

    @property
    def pending(self) -> bool:
        """A changed table waits to be published (at the next sample)."""
        return self._dirty

    def outgoing(self, wall: float) -> bytes | None:
        """The table to publish now: at start and at once after a change, then once every
        RESEND s (wall), so a restarted simulator or autopilot converges."""
        due = self._dirty or (self._sent_wall is not None and wall - self._sent_wall >= RESEND)
        if not due or not math.isfinite(wall):
            return None
        self._dirty = False
        self._sent_wall = wall
        return self.table().encode()
