"""The top floor: the ``sil`` command and the tools built on both processes.

Launcher (``sil up``), Zenoh router, signing keys, compose generator, benchmark and the
flight-quality lab. Tools may import everything below them (:mod:`autopilot`,
:mod:`simulator`, :mod:`sil_contract`); nothing below imports a tool.
"""

__version__ = "0.1.0"
