"""A flight already in memory (the lab's) written to a ``.rrd`` with the live view's
entities and blueprint, so ``rerun FILE.rrd`` shows it the way ``sil view`` would."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from sil_contract import frames
from sil_tools.view import log

CHUNK = 500  # samples per batch sent


def write_flight(path: Path, t: np.ndarray, X: np.ndarray, w: np.ndarray, desired: np.ndarray,
                 note: str, vid: int = 1) -> Path:
    """``t`` sim time [s] (N,), ``X`` true paper state (N, 12), ``w`` rotor speeds (N, 4),
    ``desired`` the scenario's position NWU (N, 3); ``note`` is the summary text."""
    rec = log.new_recording()
    try:
        rec.set_sinks(rr.FileSink(str(path)), default_blueprint=log.blueprint([vid]))
        log.declare_world(rec)
        fl = log.FlightLog(rec, vid, error_of="desired")
        fl.note(0, note)
        for k in range(len(t)):
            tk = log.ns(float(t[k]))
            pos, _, rpy, rates = frames.state_to_mavlink(tuple(X[k]))
            fl.pose(tk, pos, rpy, rates, tuple(w[k]))
            ref = frames.nwu_to_ned(tuple(desired[k]))
            fl.reference(tk, ref, tuple(a - b for a, b in zip(pos, ref)))
            if k % CHUNK == CHUNK - 1:
                fl.flush()
        fl.flush()
        rec.flush(timeout_sec=30.0)
    finally:
        rec.disconnect()
    return Path(path)
