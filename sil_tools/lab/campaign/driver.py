"""``sil lab campaign`` and ``sil lab replay``: run a campaign file, resume it, report it, and
fly any of its runs again from the index alone."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sil_tools.lab.campaign import engines, spec
from sil_tools.lab.campaign.report import (code_fingerprint, summarize, write_docs, write_report,
                                           write_summary)
from sil_tools.lab.campaign.runs import VOLATILE, build, columns, encode, fly_run, flight
from sil_tools.lab.campaign.spec import CampaignError
from sil_tools.lab.campaign.store import Store


def default_out(c: spec.Campaign) -> Path:
    return Path("lab-out") / f"campaign-{c.name}"


class _Stop:
    """SIGINT/SIGTERM: finish the rows in hand, write the summary, exit 130."""

    def __init__(self):
        self.hit = False
        self._old = {}

    def __enter__(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._on)
        return self

    def _on(self, signum, frame):
        if self.hit:  # a second Ctrl-C: do not wait for anything
            raise KeyboardInterrupt
        self.hit = True

    def __call__(self) -> bool:
        return self.hit

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)


def run(args) -> int:
    c = spec.load(args.file)
    runs = args.runs or c.runs
    out = Path(args.out) if args.out else default_out(c)
    store = Store(out, c)
    try:
        timing = {}
        if args.report_only and (out / "summary.json").exists():  # keep how the rows were flown
            import json
            try:
                timing = json.loads((out / "summary.json").read_text(encoding="utf-8")).get("timing") or {}
            except ValueError:
                timing = {}
        if not args.report_only:
            todo = store.todo(runs)
            have = store.rows()
            done = [r for i, r in have.items() if i < runs and not r["error"]]
            prog = engines.Progress(runs, runs - len(todo), sum(r["success"] == "1" for r in done))
            engine = f"on Ray ({args.ray})" if args.ray else f"locally ({args.jobs} processes)"
            print(f"campaign {c.name}: {runs} runs, {len(todo)} to fly {engine}; rows in {store.csv}",
                  file=sys.stderr)

            def on_row(row):
                store.append(row)
                prog.update(row)

            t0 = time.monotonic()
            cpus = args.jobs
            with _Stop() as stop:
                if todo:
                    if args.ray:
                        cpus = engines.run_ray(c, todo, args.ray, args.jobs, on_row, stop)["cpus"]
                    else:
                        engines.run_local(c, todo, args.jobs, on_row, stop)
                prog.end()
                interrupted = stop.hit
            wall = time.monotonic() - t0
            timing = {"engine": "ray" if args.ray else "local", "cpus": cpus, "wall_s": wall,
                      "flown": prog.new, "runs_per_s": prog.new / wall if wall > 0 and prog.new else 0.0}
            if interrupted:
                print(f"campaign {c.name}: interrupted after {prog.new} runs; run the same command "
                      "again to resume", file=sys.stderr)
        rows = [r for r in store.values() if r["index"] < runs]
        s = summarize(c, rows, timing)
        write_summary(out, s)
        write_report(c, rows, s, out)
        if args.docs:
            cmd = f"sil lab campaign {args.file} --runs {runs}"
            write_docs(c, rows, s, Path(args.docs), cmd)
        _print_summary(s, out)
        if not args.report_only and interrupted:
            return 130
        return 0
    finally:
        store.close()


def _print_summary(s: dict, out: Path) -> None:
    for g in s["groups"]:
        if g["scenario"] == "all":
            lo, hi = g["ci"]
            rate = f"{100 * g['rate']:.1f} %" if g["n"] else "-"
            print(f"{g['controller']:14} success {rate} ({100 * lo:.1f}-{100 * hi:.1f} %, n {g['n']}), "
                  f"crashes {g['crashes']}, errors {g['errors']}")
    print(f"summary {out / 'summary.json'}, report {out / 'report.md'}")


def _stored_row(path: str, c: spec.Campaign, index: int, out: str | None) -> dict | None:
    d = Path(out) if out else (Path(path) if Path(path).is_dir() else None)
    if d is None or not (d / "runs.csv").exists():
        return None
    return Store(d, c, create=False).rows().get(index)


def replay(args) -> int:
    c = spec.load(args.file)
    i = args.index
    row = fly_run(c, i)
    cols = columns(c)
    run_ = build(c, i)
    p = run_.plan
    vals = ", ".join(f"{d.axis} {run_.values[d.axis][0]:.4g}" for d in c.dispersions
                     if d.applies(p.scenario) and (p.mode == "mc" or d.axis == p.axis))
    print(f"run {i}: draw {p.draw} ({p.mode}{' ' + p.axis if p.axis else ''}), {p.scenario}, {p.controller}, "
          f"world seed {run_.seed}; {vals or 'nominal'}")
    if row.get("error"):
        print(f"run {i}: error: {row['error']}")
    else:
        metrics = ", ".join(f"{k} {row[k]:.4g}" for k in ("rms", "max", "overshoot_pct", "settle10_s", "max_dev",
                                                           "recover_s", "complete_s", "xtrack_max")
                            if isinstance(row.get(k), float) and not math.isnan(row[k]))
        print(f"run {i}: {'success' if row['success'] else 'FAILED: ' + row['reason']}; severity "
              f"{row['severity']:.3g}; {metrics}")
    status = 0
    stored = _stored_row(args.file, c, i, args.out)
    if stored is not None:
        mine = encode(row, cols)
        diff = [k for k in cols if k not in VOLATILE and mine[k] != stored[k]]
        if diff:
            print(f"run {i}: differs from the stored row in {', '.join(diff)} (stored by code "
                  f"other than {code_fingerprint()}?)")
            status = 1
        else:
            print(f"run {i}: identical to the stored row, bit for bit")
    if args.stack:
        status = max(status, _replay_stack(c, i, args))
    return status


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def to_toml(data: dict, top: str | None = None) -> str:
    """A mapping of scalars, lists and one level of tables as TOML (floats exact)."""
    lines = []
    if top is not None:
        lines.append(f"[{top}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in data.items()]
        return "\n".join(lines) + "\n"
    for sec, body in data.items():
        lines.append(f"[{sec}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in body.items()]
        lines.append("")
    return "\n".join(lines)


def _replay_stack(c: spec.Campaign, i: int, args) -> int:
    """Fly run i through the two-process stack (simulator + autopilot over Zenoh) and compare
    its recorded truth with the in-process flight."""
    import socket

    import numpy as np

    from sil_tools import procs
    run_, f = flight(c, i)
    d = Path(args.out or tempfile.mkdtemp(prefix=f"sil-replay-{i}-")) / f"replay-{i}"
    d.mkdir(parents=True, exist_ok=True)
    (d / "world.toml").write_text(to_toml(run_.world), encoding="utf-8")
    (d / "airframe.toml").write_text(to_toml(run_.airframe, "airframe"), encoding="utf-8")
    rec = d / "truth.csv"
    zport = procs.free_port(socket.SOCK_STREAM)
    py = sys.executable
    sim = [py, "-m", "simulator", "--world", str(d / "world.toml"), "--airframe", str(d / "airframe.toml"),
           "--seed", str(run_.seed), "--duration", repr(f.epoch + run_.t_end), "--record", str(rec),
           "--truth-rate", "0", "--zenoh-port", str(zport), "--truth-port", str(procs.free_port()),
           "--speed", repr(args.speed), "--log-level", "WARNING"]
    ap = [py, "-m", "autopilot", "--lab-scenario", run_.plan.scenario, "--lab-t0", repr(run_.t0),
          "--controller", run_.plan.controller, "--airframe", c.airframe, "--zenoh-port", str(zport),
          "--api-port", str(procs.free_port()), "--gcs-port", str(procs.free_port()), "--gcs-bind-port", "0",
          "--api-bind-port", "0", "--data-dir", str(d / "autopilot"), "--no-tlog", "--log-level", "WARNING"]
    if c.estimator != "truth":  # both processes on the campaign's estimator
        sim += ["--estimator", c.estimator]
        ap += ["--estimator", c.estimator]
    print(f"run {i}: flying the two-process stack (files in {d})")
    with open(d / "simulator.log", "wb") as sl, open(d / "autopilot.log", "wb") as al:
        ps = [subprocess.Popen(sim, stdout=sl, stderr=subprocess.STDOUT),
              subprocess.Popen(ap, stdout=al, stderr=subprocess.STDOUT)]
        try:
            ps[0].wait(timeout=max(120.0, 20.0 * run_.t_end))
        except subprocess.TimeoutExpired:
            print(f"run {i}: the stack did not finish; logs in {d}")
            return 1
        finally:
            procs.stop_processes(ps)
    two = np.loadtxt(rec, delimiter=",", ndmin=2)
    two = two[two[:, 0] >= f.epoch - 1e-9]  # the in-process flight's rows start at the scenario's clock
    n = min(len(two), len(f.t))
    if n == 0:
        print(f"run {i}: the stack recorded nothing; logs in {d}")
        return 1
    err = float(np.abs(two[:n, 1:13] - f.X[:n]).max())
    print(f"run {i}: two-process stack vs in-process over {n} samples: max state difference {err:.3g}")
    return 0 if err <= 1e-9 else 1
