"""``sil lab step|helix|line|robustness|report|campaign|replay|rotor-loss``: the flight-quality lab's commands.

Scenario commands fly through the real stack and MAVLink by default (``--in-process`` for the
same code without processes), judge from the simulator's truth, print a table, and write
metrics (JSON, CSV) and PNG figures to ``--out``. ``report`` runs everything and regenerates
``docs/results.md``. Heavy imports (numpy, matplotlib, pymavlink) happen only when a lab
command runs, so ``sil up`` stays light.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from autopilot.control import registry
from sil_contract import runconfig

WORLDS = ("calm", "moderate")


_positive_int = runconfig.whole_number(1, 100_000, "count")


_runs = runconfig.whole_number(1, 10_000_000, "runs")
_index = runconfig.whole_number(0, 10_000_000, "run index")


def _common(p: argparse.ArgumentParser, out_default: str = "lab-out") -> None:
    p.add_argument("--world", choices=[*WORLDS, "both"], default="both",
                   help="disturbance profile: calm (the paper's world), moderate (noise + 5 m/s "
                        "wind + light turbulence) or both (default: both)")
    p.add_argument("--controller", choices=[*registry.NAMES, "both", "all"], default="both",
                   help=f"one of {', '.join(registry.NAMES)} (backstepping: the paper's laws with the "
                        "robust inner loop; backstepping-paper: the paper's laws, pure; pid: a cascaded "
                        "PID; px4: PX4's controller structure and gains), or both / all: every one of "
                        "them (default: both)")
    p.add_argument("--seed", type=int, default=1, help="world seed (default: 1)")
    p.add_argument("--jobs", type=_positive_int, default=2,
                   help="flights run in parallel (default: 2, one per core)")
    p.add_argument("--out", default=out_default, metavar="DIR",
                   help="where metrics and figures go (default: %(default)s)")


def _flight_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--in-process", action="store_true",
                   help="fly the in-process lockstep loop (same code, no processes, no MAVLink) "
                        "instead of the real stack")
    p.add_argument("--speed", type=runconfig.positive_float, default=2.0,
                   help="sim speed of the real stack, sim seconds per wall second (default: 2)")


def _rrd_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rrd", action="store_true",
                   help="also write each flight as a Rerun recording (.rrd, next to the PNGs; "
                        "open with `rerun FILE.rrd`): the [view] extra")


def register(sub) -> None:
    """Add ``sil lab ...`` to the ``sil`` command's subparsers."""
    lab = sub.add_parser("lab", help="flight-quality lab: step, helix, line, robustness, report, campaign, replay, "
                         "rotor-loss",
                         description="Fly the paper's scenarios through the stack, measure them "
                                     "against the paper's claims and targets, plot them.")
    lab.set_defaults(run=main)
    lsub = lab.add_subparsers(dest="lab_command", metavar="SCENARIO", required=True)
    for name, text in (("step", "1 m steps in x, y, z from hover: rise, 2 %% settling, overshoot, "
                                "against the thrust-limited minimum time"),
                       ("helix", "helix r = 2 m, 1 m/s, climbing 0.2 m/s: tracking errors, saturation"),
                       ("line", "6 m diagonal climbing line at 1 m/s: tracking errors, saturation")):
        p = lsub.add_parser(name, help=text, description=text)
        _common(p)
        _flight_args(p)
        _rrd_arg(p)
    p = lsub.add_parser("robustness", help="Monte Carlo over mass, inertia, drag and wind (in-process)",
                        description="Monte Carlo: mass +-20 %, inertia +-30 %, drag x0.5-2, wind "
                                    "0-8 m/s with light turbulence and sensor noise; the controller "
                                    "keeps nominal parameters; helix; success = no crash and RMS "
                                    "under the bound.")
    _common(p)
    p.add_argument("--runs", type=_positive_int, default=200, help="runs per controller (default: 200)")
    p.add_argument("--replay", type=int, default=None, metavar="SEED",
                   help="fly one run again (a worst case's seed) and plot it")
    p = lsub.add_parser("report", help="run every scenario and the robustness study, write docs/results.md",
                        description="Regenerate docs/results.md and docs/results/ (tables, "
                                    "metrics, figures): every scenario, both worlds, both "
                                    "controllers, through the real stack, plus the Monte Carlo.")
    _flight_args(p)
    p.add_argument("--runs", type=_positive_int, default=200, help="Monte Carlo runs per controller (default: 200)")
    p.add_argument("--jobs", type=_positive_int, default=2, help="parallel flights (default: 2)")
    p.add_argument("--seed", type=int, default=1, help="world seed of the scenario flights (default: 1)")
    p.add_argument("--docs", default="docs", metavar="DIR", help="docs directory (default: docs)")
    p = lsub.add_parser(
        "campaign", help="robustness campaign from a TOML file: dispersions x scenarios x controllers, "
                         "locally or on Ray, resumable",
        description="Fly a campaign file (campaigns/*.toml, or a shipped name: "
                    "robustness, smoke): every run seeded by its index, rows appended to "
                    "OUT/runs.csv as they land (an interrupted campaign resumes with the same "
                    "command), then OUT/summary.json and OUT/report.md with figures.")
    p.add_argument("file", nargs="?", metavar="FILE", help="campaign TOML file, or a shipped campaign name")
    p.add_argument("--runs", type=_runs, default=None,
                   help="runs 0..N-1 (default: the file's campaign.runs); a larger N extends the campaign")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory (default: lab-out/campaign-NAME); the same DIR resumes")
    p.add_argument("--jobs", type=_positive_int, default=2,
                   help="local worker processes, or the CPUs of --ray local (default: 2)")
    p.add_argument("--ray", default=None, metavar="auto|local|ADDRESS",
                   help="fly on Ray: auto = the cluster running on this machine, local = a "
                        "private one with --jobs CPUs, HOST:PORT = that cluster's head (needs "
                        "the [ray] extra)")
    p.add_argument("--report-only", action="store_true", help="fly nothing: summary and report from the stored rows")
    p.add_argument("--docs", default=None, metavar="DIR",
                   help="also write the campaign's section of DIR/results.md: the robustness section for a "
                        "truth-fed campaign (figures in DIR/results/campaign/), a section of its own for a "
                        "campaign on the EKF or a truth-fed twin (campaign.beside; figures in "
                        "DIR/results/campaign-NAME/)")
    p.add_argument("--list-axes", action="store_true", help="print the dispersion axes and exit")
    p = lsub.add_parser("rotor-loss", help="one rotor lost in flight: detection and the landing "
                        "dispersion over seeded draws (in-process)",
                        description="Hover-hold and line from HOVER, one rotor lost at a drawn time, "
                                    "wind up to 5 m/s: detection delay, tilt and vertical speed at "
                                    "touchdown, distance from the failure (truth); or, with "
                                    "--false-alarms N, robustness.toml's Monte Carlo runs checked "
                                    "for a rotor-loss alarm.")
    p.add_argument("--draws", type=_positive_int, default=40, help="seeded draws (default: %(default)s)")
    p.add_argument("--seed", type=int, default=1, help="seed of the draws (default: 1)")
    p.add_argument("--controller", default="backstepping", choices=(*registry.NAMES, "all"),
                   help="the controller flying until the loss, or all of them in turn (default: %(default)s)")
    p.add_argument("--docs", default=None, metavar="DIR",
                   help="also write the rotor-loss section of DIR/results.md (between its markers)")
    p.add_argument("--false-alarms", type=runconfig.whole_number(0, 10_000_000, "runs"), default=0, metavar="N",
                   help="instead: fly N Monte Carlo runs of robustness.toml and count alarms")
    p = lsub.add_parser("replay", help="fly one campaign run again from its index (in-process, or the stack)",
                        description="Fly run INDEX of a campaign again: in-process with the same result "
                                    "bit for bit (compared with the stored row when FILE is an output "
                                    "directory or --out has one), or through the two-process stack.")
    p.add_argument("file", metavar="FILE", help="campaign TOML file, shipped name, or a campaign output directory")
    p.add_argument("--run", dest="index", type=_index, required=True, metavar="INDEX", help="the run's index")
    p.add_argument("--stack", action="store_true",
                   help="also fly it through the simulator and autopilot processes (Zenoh lockstep) "
                        "and compare their truth with the in-process flight")
    p.add_argument("--speed", type=runconfig.non_negative_float, default=0.0,
                   help="--stack: sim speed, sim seconds per wall second; 0 = as fast as possible (default: 0)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="campaign output directory to compare with, and where --stack leaves its files")


def main(args) -> int:
    if args.lab_command == "campaign" and args.list_axes:
        from sil_tools.lab.campaign import axes
        print(axes.table())
        return 0
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        runconfig.fail("sil lab", "the lab draws figures with matplotlib: pip install -e '.[lab]'")
    if getattr(args, "rrd", False):
        from sil_tools.view.cli import check_extra
        check_extra("sil lab", "--rrd")
    from sil_tools.lab import report, runner
    from sil_tools.lab.campaign import driver
    from sil_tools.lab.campaign.spec import CampaignError
    try:
        cmd = args.lab_command
        if cmd in ("campaign", "replay"):
            if args.file is None:
                runconfig.fail(f"sil lab {cmd}", "a campaign FILE is needed (or --list-axes)")
            try:
                return driver.run(args) if cmd == "campaign" else driver.replay(args)
            except CampaignError as e:
                runconfig.fail(f"sil lab {cmd}", str(e))
        if cmd == "rotor-loss":
            from sil_tools.lab import rotorloss
            return rotorloss.run(args)
        if cmd == "step":
            runner.run_scenarios(args, ["step-x", "step-y", "step-z"])
        elif cmd in ("helix", "line"):
            runner.run_scenarios(args, [cmd])
        elif cmd == "robustness":
            runner.run_robustness(args)
        elif cmd == "report":
            report.write(args)
        return 0
    except runner.LabFailure as e:
        print(f"sil lab: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        runconfig.fail("sil lab", f"{getattr(e, 'filename', '') or ''} {e.strerror or e}".strip())
