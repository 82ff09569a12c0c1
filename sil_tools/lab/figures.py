"""PNG figures like the paper's Figs. 5-9: 3D trajectory, desired vs real x, y, z over time."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sil_tools.lab.inprocess import Flight  # noqa: E402
from autopilot.guidance.trajectories import HOVER  # noqa: E402

COLORS = {"backstepping": "tab:blue", "pid": "tab:orange"}


def path_figure(flights: dict[str, Flight], title: str, out: Path) -> Path:
    """3D trajectory plus x, y, z against time; ``flights`` maps controller -> flight."""
    fig = plt.figure(figsize=(12, 6.5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    axes = [fig.add_subplot(3, 2, 2 * i + 2) for i in range(3)]
    ref_drawn = False
    for name, f in flights.items():
        m = f.t >= f.t0 - 1.0
        if not ref_drawn:
            ax3.plot(*f.ref[m].T, "k--", lw=1.2, label="desired")
            for i, a in enumerate(axes):
                a.plot(f.t[m], f.ref[m, i], "k--", lw=1.2, label="desired")
            ref_drawn = True
        ax3.plot(*f.pos[m].T, color=COLORS.get(name), lw=1.0, label=name)
        for i, a in enumerate(axes):
            a.plot(f.t[m], f.pos[m, i], color=COLORS.get(name), lw=1.0, label=name)
    ax3.set_xlabel("x north [m]")
    ax3.set_ylabel("y west [m]")
    ax3.set_zlabel("z up [m]")
    ax3.legend(loc="upper left", fontsize=8)
    for i, a in enumerate(axes):
        a.set_ylabel(f"{'xyz'[i]} [m]")
        a.grid(alpha=0.3)
    axes[-1].set_xlabel("sim time [s]")
    axes[0].legend(fontsize=8, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def step_figure(flights: dict[str, dict[int, Flight]], title: str, out: Path) -> Path:
    """One panel per axis: the 1 m step response of each controller; ``flights[ctl][axis]``."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=True)
    for axis, a in enumerate(axes):
        drawn = False
        for name, per_axis in flights.items():
            f = per_axis.get(axis)
            if f is None:
                continue
            m = f.t >= f.t0 - 1.0
            if not drawn:
                a.plot(f.t[m] - f.t0, f.ref[m, axis] - HOVER[axis], "k--", lw=1.2, label="setpoint")
                a.axhspan(0.98, 1.02, color="0.85", label="2 % band")
                drawn = True
            a.plot(f.t[m] - f.t0, f.pos[m, axis] - HOVER[axis], color=COLORS.get(name), label=name)
        a.set_title(f"{'xyz'[axis]} step")
        a.set_xlabel("time after the step [s]")
        a.grid(alpha=0.3)
    axes[0].set_ylabel("response [m]")
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def robustness_figure(results: dict[str, list[dict]], bound: float, out: Path) -> Path:
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4))
    for name, rs in results.items():
        rms = np.array([r["rms"] for r in rs])
        a1.hist(np.clip(rms, 0, 0.5), bins=40, range=(0, 0.5), alpha=0.6, color=COLORS.get(name), label=name)
        a2.scatter([r["wind"] for r in rs], rms, s=8, color=COLORS.get(name), label=name)
    for a in (a1, a2):
        a.axvline(bound, color="r", lw=1) if a is a1 else a.axhline(bound, color="r", lw=1)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    a1.set_xlabel("helix RMS 3D error [m] (clipped at 0.5)")
    a1.set_ylabel("runs")
    a2.set_xlabel("mean wind [m/s]")
    a2.set_ylabel("helix RMS 3D error [m]")
    a2.set_yscale("log")
    fig.suptitle(f"Monte Carlo robustness (red: success bound {bound} m)")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
