"""``sil view``: a live 3D view of the flight and tlog replay in Rerun (the ``[view]`` extra).

- :mod:`~sil_tools.view.log`: what is drawn (entities, blueprint), transport-free; the live
  view, the tlog replay and the lab's ``.rrd`` files all log through it;
- :mod:`~sil_tools.view.live`: one more Zenoh subscriber of the observer keys
  (``sil/<id>/truth``, ``/status``, ``/mission``), never of the lockstep ones;
- :mod:`~sil_tools.view.tlog`: a tlog of this vehicle into the same views;
- :mod:`~sil_tools.view.serve`: Rerun's own viewer binary as a child (web viewer on
  loopback, or the native viewer);
- :mod:`~sil_tools.view.cli`: the command.

Only :mod:`~sil_tools.view.cli` is imported by ``sil``; the rest imports ``rerun`` and is
loaded when a view runs.
"""
