"""The robust default's smoke campaign (issue 17): 25 Monte Carlo draws of every dispersion
axis at once (campaigns/robust-smoke.toml), flown in-process on one worker: no crash, no
error (the paper's laws, pure, crash in 8 of the same 25 draws). The study itself
(campaigns/robustness.toml, 10,000 runs) runs outside the suite."""

from __future__ import annotations

import time

from sil_tools.lab.campaign import engines, spec

BOUND_S = 240.0  # wall seconds the 25 runs may take on a loaded machine (~0.5 s each alone)


def test_the_robust_default_flies_25_monte_carlo_draws_without_a_crash():
    c = spec.load("robust-smoke")
    assert c.runs == 25 and c.mode == "monte-carlo" and c.controllers == ("backstepping",)
    rows = {}
    start = time.monotonic()
    engines.run_local(c, list(range(c.runs)), 1, lambda r: rows.__setitem__(r["index"], r))
    assert time.monotonic() - start < BOUND_S
    assert sorted(rows) == list(range(25))
    assert not [r["error"] for r in rows.values() if r["error"]]
    crashed = sorted(i for i, r in rows.items() if r["crashed"])
    assert not crashed, f"crashed runs: {crashed} (sil lab replay robust-smoke --run N)"
