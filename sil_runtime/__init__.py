"""The bottom of the floors: how the processes run, not what they agree on.

The hot-path compiler (:mod:`~sil_runtime.jit`: ``@hot``, numba where it can) and CPU
placement (:mod:`~sil_runtime.placement`: which CPUs a simulator/autopilot pair runs on).
Both processes and the tools use them; they import nothing of the project
(docs/architecture.md "The floors").
"""
