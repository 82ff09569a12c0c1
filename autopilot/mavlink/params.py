"""The MAVLink parameter protocol: PARAM_REQUEST_LIST / _READ / PARAM_SET -> PARAM_VALUE.

INT32 values travel bytewise (the int's four bytes in the float), as PX4 sends them. A
PARAM_SET is validated by the store, then the whole new value set is built into a
:class:`~autopilot.params.table.Tuning` and applied (all or nothing); a refused set is
answered with the unchanged value and a STATUSTEXT.
"""

from __future__ import annotations

import logging

from autopilot.params import table
from autopilot.params.spec import INT32
from autopilot.params.store import ParamStore, decode_value, encode_value
from autopilot.params.table import BY_NAME, ParamError

log = logging.getLogger("autopilot.params")


class ParamService:
    """The parameter protocol on the vehicle's links, for the commander and the controller
    it configures (``controller`` None: the commander's part only, e.g. without a flight loop)."""

    def __init__(self, store: ParamStore, airframe, commander, controller=None, statustext=None,
                 links: list = (), listeners: tuple = (), on_change=None):
        self.store = store
        self.airframe = airframe  # the loaded airframe: name and g of the nominal model
        self.commander = commander
        self.controller = controller
        self.statustext = statustext or (lambda link, text, sev: None)
        self.links = links  # every link of the vehicle: echoes go to all
        self.listeners = tuple(listeners)  # called with each Tuning put into effect (the flight log's settings)
        self.on_change = on_change or (lambda name, value, integer: None)  # an accepted PARAM_SET (the flight log)

    def configure(self, values: dict) -> None:
        """Put a complete value set into effect, or raise :class:`ParamError` (nothing changed)."""
        tuning = table.build(values, self.airframe)
        table.apply(tuning, self.commander, self.controller)
        for listener in self.listeners:
            listener(tuning)

    def value_msg(self, mav, name: str):
        p = BY_NAME[name]
        return mav.param_value_encode(name.encode(), encode_value(p, self.store.get(name)), p.type,
                                      len(self.store), self.store.index[name])

    def handle(self, msg, link, addr) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for p in self.store.defs:
                link.send(self.value_msg(link.mav, p.name), to=addr)
        elif kind == "PARAM_REQUEST_READ":
            name = _param_id(msg.param_id)
            if msg.param_index >= 0:
                if msg.param_index >= len(self.store):
                    self.statustext(link, f"Param index {msg.param_index} unknown", 4)
                    return
                name = self.store.defs[msg.param_index].name
            if name not in BY_NAME:
                self.statustext(link, f"Param {name} unknown", 4)
                return
            link.send(self.value_msg(link.mav, name), to=addr)
        elif kind == "PARAM_SET":
            self._set(msg, link, addr)

    def _set(self, msg, link, addr) -> None:
        name = _param_id(msg.param_id)
        if name not in BY_NAME:
            self.statustext(link, f"Param {name} unknown: not set", 4)
            return
        try:
            value = decode_value(msg.param_type, msg.param_value)
            self.store.check(name, value, msg.param_type)
            self.store.set_many({name: value}, validate=self.configure)
            log.info("param %s = %s", name, self.store.get(name))
            self.on_change(name, self.store.get(name), BY_NAME[name].type == INT32)
        except ParamError as e:
            self.statustext(link, str(e), 4)
        except OSError as e:  # applied, but could not be saved: say so (the value stays live)
            log.error("cannot save parameters: %s", e)
            self.statustext(link, f"Param {name} set, but not saved", 3)
        # the echo to the requester, and to every other link's peers: PX4 broadcasts a changed
        # value, and QGC and MAVSDK on the other link track it (MAVSDK's failure plugin reads
        # SYS_FAILURE_EN from it)
        link.send(self.value_msg(link.mav, name), to=addr)
        for other in self.links:
            if other is not link:
                other.send(self.value_msg(other.mav, name))


def _param_id(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]
