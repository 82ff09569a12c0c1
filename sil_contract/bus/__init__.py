"""The Zenoh bus between simulator and autopilot, one module per concern (docs/zenoh.md):

- :mod:`~sil_contract.bus.keys`: every key name (``sil/<id>/...``), in one place;
- :mod:`~sil_contract.bus.wire`: the lockstep path's messages (state, actuators, the gated
  clock, the fault table) and the one rule every message follows (magic byte, version);
- :mod:`~sil_contract.bus.observers`: what views and loggers read (truth, status, mission);
- :mod:`~sil_contract.bus.link`: the Zenoh session settings, the publishers' settings and the
  lockstep receiver.
"""
