"""Tunables: every MAVLink parameter declared once, next to the code it tunes.

:mod:`~autopilot.params.spec` is how a dataclass field becomes a parameter (name, default,
range, unit, meaning); :mod:`~autopilot.params.table` collects the declarations into the
one table the vehicle serves and :mod:`~autopilot.params.store` holds, validates and
persists the values. The MAVLink parameter protocol is :mod:`autopilot.mavlink.params`.
"""
