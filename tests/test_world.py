"""World realism: sensor noise, Dryden wind, gusts, motor lag, world TOMLs (issue 3)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from sil_contract import airframe
from simulator import worldconfig
from simulator.motors import Motors
from simulator.wind import W20, Gust, Wind, dryden_scales
from simulator.world import World

AF = airframe.load()


def test_noise_reaches_the_sample_but_not_the_truth():
    w = World(AF, config=worldconfig.load("moderate"), seed=1)
    truth = w.X
    sample = w.measure()
    assert w.X == truth  # measuring does not disturb the plant
    assert sample != truth
    err = np.array(sample) - np.array(truth)
    assert abs(err[0]) < 5 * 0.02 and abs(err[6]) < 5 * 0.0035  # 5 sigma


def test_calm_world_draws_nothing_and_is_the_paper_world():
    w = World(AF)
    assert w.measure() == w.X
    hover = (AF.w_hover * 1.1,) * 4
    w.advance(hover)
    ref = World(AF)
    ref.advance(hover, wind=(0.0, 0.0, 0.0))
    assert w.X == ref.X


def test_same_seed_same_world_other_seed_other_world():
    def run(seed):
        w = World(AF, config=worldconfig.load("moderate"), seed=seed)
        out = []
        for _ in range(200):
            out.append(w.measure())
            w.advance((AF.w_hover * 1.05,) * 4)
        return out
    assert run(7) == run(7)
    assert run(7) != run(8)


def test_dryden_light_turbulence_has_the_standards_deviation():
    sig, L = dryden_scales(3.0, W20["light"])
    # MIL-F-8785C at the 10 ft floor: sigma_w = 0.1 W20, sigma_u = sigma_w / 0.185^0.4
    assert sig[2] == pytest.approx(0.1 * 15 * 0.514444)
    assert sig[0] == pytest.approx(sig[2] / (0.177 + 0.00823) ** 0.4)
    assert L[2] == pytest.approx(3.048)
    wind = Wind((5.0, 0.0, 0.0), W20["light"], 3.0, None, 0.004, np.random.default_rng(2))
    a = np.array([wind.sample(i * 0.004) for i in range(100_000)])
    # 400 s is ~87 correlation times of u (L_u/V = 4.6 s): sample std within 15 %
    assert a[:, 0].mean() == pytest.approx(5.0, abs=0.6)
    for i in range(3):
        assert a[:, i].std() == pytest.approx(sig[i], rel=0.15)


def test_gust_is_one_minus_cosine():
    g = Gust(1.0, 2.0, (0.0, 3.0, 0.0))
    assert g.at(0.5) == (0.0, 0.0, 0.0)
    assert g.at(2.0)[1] == pytest.approx(3.0)
    assert g.at(3.5) == (0.0, 0.0, 0.0)


def test_mean_wind_pushes_the_vehicle_through_drag():
    w = World(AF, config=worldconfig.WorldConfig(wind_mean=(4.0, 0.0, 0.0)))
    w.X = (0.0,) * 4 + (5.0,) + (0.0,) * 7  # airborne, level
    w.landed = False
    for _ in range(25):
        w.advance((AF.w_hover,) * 4)
    assert w.X[1] > 0.0  # accelerated downwind by Cd (v_wind - v) / m


def test_motor_lag_is_first_order():
    m = Motors(0.05, 0.001)
    w = (0.0,) * 4
    for _ in range(50):  # one time constant
        w = m.step(w, (100.0,) * 4)
    assert w[0] == pytest.approx(100.0 * (1 - math.exp(-1)), rel=1e-9)
    assert Motors(0.0, 0.001).step((1.0,) * 4, (2.0,) * 4) == (2.0,) * 4


def test_world_toml_errors_are_clear(tmp_path):
    bad = tmp_path / "w.toml"
    bad.write_text("[wind]\nmean_ned = [1, 2]\n")
    with pytest.raises(worldconfig.WorldError, match="mean_ned"):
        worldconfig.load(str(bad))
    with pytest.raises(worldconfig.WorldError, match="no shipped world"):
        worldconfig.load("stormy")
    with pytest.raises(worldconfig.WorldError, match="turbulence"):
        worldconfig.turbulence_w20("gale")


@pytest.mark.parametrize("flags", [["--world", "stormy"], ["--turbulence", "gale"], ["--wind", "1,2"]])
def test_sim_rejects_bad_world_flags_in_one_line(flags):
    r = subprocess.run([sys.executable, "-m", "simulator", *flags], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("sil-sim: error:")
