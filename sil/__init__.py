"""Shared pieces of the SIL stack: the Zenoh bus contract, frames, airframe, launcher.

Both processes (``simulator`` and ``autopilot``) depend on this package; it depends on
neither of them.
"""

__version__ = "0.1.0"
