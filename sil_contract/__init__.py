"""The bottom floor: what the simulator and the autopilot must agree on.

The Zenoh bus contract (:mod:`~sil_contract.bus`: keys, wire codecs, the Zenoh link),
the frame conversions (:mod:`~sil_contract.frames`), the airframe data
(:mod:`~sil_contract.airframe`), MAVLink over UDP (:mod:`~sil_contract.mavudp`) with
signing (:mod:`~sil_contract.signing`), sim-time schedules and the command-line
conventions every process follows (:mod:`~sil_contract.cli`). It imports neither process
and none of the tools above it.
"""
