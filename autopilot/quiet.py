"""The autopilot's side of the quiescent lockstep (docs/lockstep.md "Quiescence").

A vehicle disarmed on the ground with its motors stopped cannot change its state, so its
answer to each sample is the same stopped rotors and a control step that keeps nothing of
the samples before (the state filter follows a landed sample, the controller and the
rotor-loss detector restart when the motors next spin, the commander's timers count only
while armed). The autopilot then offers quiescence with its answer
(``ActuatorCommand.quiet_until``): the simulator integrates the periods before that sim time
without sending them. The few samples that still come (``QUIET_SPAN_S`` apart, or the simulator's keepalive) are
stepped as always; the telemetry due in the periods skipped before each is sent from it,
stamped with those periods' times, so the streams keep their rates and a gated clock's hold
still follows every output of the steps before it.

Anything that can change the vehicle wakes the pair at once: a datagram on a MAVLink link
(:class:`InputWatch` sees it while the main thread waits, the step after it reads it), a
fault table to send, a service mid-transfer; the simulator's own wake-ups (a grant, a new
fault table, the vehicle off the ground) are in :mod:`simulator.lockstep`.
"""

from __future__ import annotations

import os
import select
import threading

from autopilot.guidance.types import Motors

QUIET_SPAN_S = 0.2  # sim seconds an offer covers: a sample at least this often while quiescent


def at_rest(stack, sample, guidance) -> bool:
    """Whether the step just taken leaves the vehicle at rest, with nothing pending that the
    next steps must do: the condition of a quiescence offer."""
    cmd, vehicle = stack.commander, stack.vehicle
    return (vehicle is not None and stack.state_live and stack.script is None
            and stack.navigation.ekf is None  # the EKF needs every sensor sample, at rest too
            and guidance.motors is Motors.OFF and not cmd.armed and sample.landed
            and not cmd.injection.pending and not busy(vehicle))


def busy(vehicle) -> bool:
    """A service that works per step: an upload, a log or FTP transfer, a flight log writing."""
    return (vehicle.missions.upload is not None or vehicle.logs.transfer is not None
            or bool(vehicle.ftp.bursts) or vehicle.flightlog.writer is not None)


class InputWatch:
    """Calls ``wake()`` (the lockstep receiver's) once when a MAVLink socket has something
    to read, while armed: the main thread waits for samples, not for sockets, while the
    simulator sends none. Disarmed until the next :meth:`arm` once it fired (the input
    stays unread until the next step reads it)."""

    def __init__(self, socks: list, wake) -> None:
        self._socks = list(socks)
        self._wake = wake
        self._armed = threading.Event()
        self._r, self._w = os.pipe()
        self._closing = False
        self.fired = False
        self._thread = threading.Thread(target=self._run, name="quiet-input", daemon=True)
        self._thread.start()

    def arm(self) -> None:
        if not self._armed.is_set():
            self.fired = False
            self._armed.set()

    def disarm(self) -> None:
        if self._armed.is_set():
            self._armed.clear()
            os.write(self._w, b"x")  # out of its select

    def _run(self) -> None:
        while not self._closing:
            self._armed.wait()
            if self._closing:
                return
            try:
                ready, _, _ = select.select(self._socks + [self._r], (), ())
            except (OSError, ValueError):  # a socket closed under us: the process is stopping
                return
            if self._r in ready:
                os.read(self._r, 64)
                continue
            if self._armed.is_set():
                self._armed.clear()
                self.fired = True
                self._wake()

    def close(self) -> None:
        self._closing = True
        self._armed.set()
        os.write(self._w, b"x")
        self._thread.join(timeout=1.0)
        os.close(self._r)
        os.close(self._w)
