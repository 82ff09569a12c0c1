"""Statistics of a campaign: Wilson intervals, success along an axis, where it drops below 95 %."""

from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054
LEVEL = 0.95  # "safe": success at or above this


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of k successes in n trials (95 % by default)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / den
    return (max(0.0, c - h), min(1.0, c + h))


def bins(values: np.ndarray, success: np.ndarray, lo: float, hi: float, n_bins: int = 10) -> list[dict]:
    """Success per equal-width bin of one axis over [lo, hi]."""
    edges = np.linspace(lo, hi, n_bins + 1) if hi > lo else np.array([lo, lo])
    idx = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, len(edges) - 2)
    out = []
    for b in range(len(edges) - 1):
        m = idx == b
        n, k = int(m.sum()), int(success[m].sum())
        out.append({"from": float(edges[b]), "to": float(edges[b + 1]), "n": n, "ok": k,
                    "rate": k / n if n else math.nan, "ci": wilson(k, n)})
    return out


def margin(values, success, lo: float, hi: float, nominal: float, two_sided: bool,
           n_bins: int = 10, level: float = LEVEL) -> dict:
    """Where success first drops below ``level`` walking from the benign end of an axis.

    One-sided axes (benign at ``lo``): ``high`` = lower edge of the first bin whose rate is
    below ``level`` (None: never in the range). Two-sided (factors, benign at ``nominal``):
    ``low`` = upper edge of the first such bin walking down from nominal, ``high`` walking up.
    ``*_cautious``: the same with the bin's Wilson lower bound instead of its rate.
    """
    values, success = np.asarray(values, float), np.asarray(success, bool)
    rows = bins(values, success, lo, hi, n_bins)
    out = {"bins": rows, "n": int(len(values)), "low": None, "high": None,
           "low_cautious": None, "high_cautious": None}
    if not two_sided:
        nominal = lo
    up = [r for r in rows if r["to"] > nominal]
    down = [r for r in reversed(rows) if r["from"] < nominal] if two_sided else []
    for key, seq, edge in (("high", up, "from"), ("low", down, "to")):
        for r in seq:
            if r["n"] and out[key] is None and r["rate"] < level:
                out[key] = r[edge]
            if r["n"] and out[key + "_cautious"] is None and r["ci"][0] < level:
                out[key + "_cautious"] = r[edge]
    return out


def percentiles(x, qs=(50, 95, 99)) -> dict:
    x = np.asarray([v for v in x if v is not None and math.isfinite(v)], float)
    return {f"p{q}": (float(np.percentile(x, q)) if len(x) else math.nan) for q in qs}
