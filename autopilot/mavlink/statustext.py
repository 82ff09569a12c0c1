"""STATUSTEXT: the vehicle's one way of saying something to the ground (a refusal's reason,
a mode change, a failsafe), on one link or all, written to the flight log too.

One :class:`StatusText` per vehicle, built before the services that speak through it
(parameters, missions, logs) and handed to each of them and to the vehicle.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Callable

from sil_contract.mavudp import MavUdpLink

log = logging.getLogger("autopilot.vehicle")

CHUNK = 50  # bytes of text per STATUSTEXT message


class StatusText:
    """Sends STATUSTEXT on ``links``; the same text at most once per interval (wall time).

    ``flightlog`` (a :class:`~autopilot.mavlink.logs.FlightLog`) records each text at the sim
    time ``clock()`` gives (the commander's). Called as ``statustext(link, text, severity)``
    by the services, with ``wall`` and ``min_interval`` by the vehicle.
    """

    def __init__(self, links: list[MavUdpLink], flightlog, clock: Callable[[], float]):
        self.links = links
        self.flightlog = flightlog
        self.clock = clock
        self._last: dict[str, float] = {}  # text -> wall time last sent
        self._text_id = 0  # id of the last chunked STATUSTEXT

    def __call__(self, link: MavUdpLink | None, text: str, severity: int,
                 wall: float | None = None, min_interval: float = 1.0) -> None:
        """Send ``text`` on ``link`` (None: every link)."""
        wall = time.monotonic() if wall is None else wall
        if wall - self._last.get(text, -math.inf) < min_interval:
            return
        self._last[text] = wall
        log.info("STATUSTEXT: %s", text)
        self.flightlog.text(self.clock(), severity, text)
        data = text.encode("utf-8")
        if len(data) <= CHUNK:
            chunks, text_id = [data], 0
        else:  # MAVLink 2: chunks of 50 bytes sharing an id; a short (or empty) last one ends it
            chunks = [data[i:i + CHUNK] for i in range(0, len(data), CHUNK)]
            if len(chunks[-1]) == CHUNK:
                chunks.append(b"")
            self._text_id = self._text_id % 0xFFFF + 1
            text_id = self._text_id
        for lk in ([link] if link else self.links):
            for seq, chunk in enumerate(chunks):
                lk.send(lk.mav.statustext_encode(severity, chunk, text_id, seq))
