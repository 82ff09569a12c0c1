"""The estimator's kernels by the hot-path rule (sil_runtime/jit.py): the compiled and the
plain-Python path give the same floats bit for bit, on a flight with every aiding event
(GPS start, loss, glitch, garbage, baro and mag loss) and on direct calls with edge cases."""

from __future__ import annotations

import math

import pytest

from sil_runtime import jit
from tests.test_hot_path import _compiled_env, _in_subprocess, _plain_env

needs_numba = pytest.mark.skipif(not jit.ENABLED, reason=f"compiled path not available here ({jit.REASON})")

CODE = """
import hashlib, math, random
import numpy as np
from sil_runtime import jit
from autopilot.estimation import kernels as K
from tests import ekf_sim as S
h = hashlib.sha256()
ev = S.Events(gps_off=((13.0, 14.5),), glitch=((15.0, 16.0, 20.0),), garbage=((16.5, 16.8),),
              baro_off=((17.0, 18.0),), mag_off=((17.5, 18.5),))
ts, es, _ = S.fly(S.circle, 19.0, 3, S.Levels(), ev)
for e in es:
    h.update(repr(tuple(e)).encode())
rnd = random.Random(5)
edge = (0.0, -0.0, 1e-300, 1e300, math.nan, math.inf, -math.inf)
for n in range(40):
    x = np.array([rnd.uniform(-2, 2) for _ in range(K.NX)])
    x[6:10] = x[6:10] / math.sqrt(sum(v * v for v in x[6:10]))
    A = np.array([[rnd.uniform(-0.1, 0.1) for _ in range(K.N)] for _ in range(K.N)])
    P = A @ A.T + np.eye(K.N) * 1e-3
    hist = np.array([[rnd.uniform(-1, 1) for _ in range(7)] for _ in range(K.H)])
    ih = np.array([rnd.randrange(K.H), rnd.choice((0, 5, K.H))], dtype=np.int64)
    out = np.zeros(8)
    e = edge[n % len(edge)] if n >= 20 else rnd.uniform(-1, 1)
    K.predict(x, P, (e, 0.01, -0.02), (0.01, e, -0.04), 0.004, (0.015, 0.35, 0.001, 0.003, 0.005), hist, ih, 1.0)
    K.fuse_nav(x, P, hist, ih, 0.9, (e, 0.3, -0.2, 0.1, e, 0.0), (0.25, 0.25, 0.5, 0.09, 0.09, 0.09),
               (5.0, 5.0, 5.0), (1.0, 1.0, 1.0), rnd.choice((0.0, 1.0)), 0.4, out)
    K.fuse_heading(x, P, hist, ih, (0.2, e, 0.4), 0.05, 2.0, 0.1, 0.09, 2.6, 0.4, out)
    K.reset_yaw(x, P, rnd.uniform(-3, 3), 0.09, 2.0, 0.1)
    K.reset_nav(x, P, hist, ih, 0.95, (0.1, e, 0.3, 0.0, 0.0, 0.0), (0.25,) * 6, (1.0, 1.0, 0.0, 1.0, 0.0, 1.0))
    rep = np.zeros(17)
    K.report(x, P, (0.01, 0.0, e), (0.0, 0.04, 0.0), 0.004, rep)
    h.update(repr((x.tolist(), P.tolist(), hist.tolist(), out.tolist(), rep.tolist(), K.all_finite(x, P))).encode())
print(jit.ENABLED, h.hexdigest())
"""


@needs_numba
def test_ekf_kernels_give_the_plain_sources_floats():
    plain = _in_subprocess(_plain_env(), CODE)
    compiled = _in_subprocess(_compiled_env(), CODE)
    assert plain.startswith("False ") and compiled.startswith("True ")
    assert plain.split()[1] == compiled.split()[1]


def test_the_estimator_is_in_the_hot_source_key():
    from tests import ROOT
    names = {p.relative_to(ROOT).as_posix() for p in jit.hot_files()}
    assert "autopilot/estimation/kernels.py" in names
