"""What ``sil view`` does once its arguments are checked: find the data, open the sinks,
log until stopped, clean up (viewer children, Zenoh session, the .rrd footer)."""

from __future__ import annotations

import os
import sys

import rerun as rr

from sil_contract import runconfig
from sil_contract.runconfig import CliError
from sil_tools.view import live, log, serve, tlog


def run(args) -> int:
    stop = runconfig.StopFlag()
    if args.nice:
        os.nice(args.nice)  # an observer yields to the lockstep (the viewer child inherits it)
    session = None
    viewers: list[serve.Viewer] = []
    rec = None
    try:
        if args.tlog:
            ids = tlog.vehicles_of(args.tlog)
            source = args.tlog
        else:
            session = live.open_session(args)
            ids = live.find_vehicles(session, args.wait, stop,
                                     expect=1 if args.zenoh_connect else args.vehicles)
            if stop:
                return 0
            if not ids:
                raise CliError(f"no SIL stack at {live.where(args)}: no simulator answered within "
                               f"{max(args.wait, 1.0):g} s (start one with `sil up`, or point "
                               "--zenoh-port / --vehicles / --zenoh-connect at it)")
            source = live.where(args)
        if args.vehicle_id:
            missing = sorted(set(args.vehicle_id) - set(ids))
            if missing and args.tlog:
                raise CliError(f"{args.tlog} has no vehicle {missing[0]} (it has {', '.join(map(str, ids))})")
            ids = sorted(set(args.vehicle_id))
        rec = log.new_recording()
        sinks = []
        if args.save:
            sinks.append(rr.FileSink(args.save))
        exe = None
        if args.spawn or args.serve or not args.save:
            exe = args.viewer_exe or serve.bundled_executable()
            if exe is None:
                raise CliError("the rerun viewer binary of the rerun-sdk wheel is missing: "
                               "reinstall the [view] extra, or give --viewer-exe")
        if args.spawn:
            viewers.append(serve.start(exe, web=False))
            sinks.append(rr.GrpcSink(viewers[-1].grpc_url))
        if args.serve or not (args.save or args.spawn):
            viewers.append(serve.start(exe, web=True, bind=args.bind, web_port=args.web_port))
            sinks.append(rr.GrpcSink(viewers[-1].grpc_url))
        rec.set_sinks(*sinks, default_blueprint=log.blueprint(ids))
        log.declare_world(rec)
        for v in viewers:
            if v.web_url:
                print(f"sil view: open {v.web_url}", flush=True)
            else:
                print("sil view: native viewer started", flush=True)
        if args.save:
            print(f"sil view: recording to {args.save}", flush=True)
        if args.tlog:
            reps = tlog.replay(args.tlog, rec, ids)
            for vid, r in reps.items():
                print(f"sil view: {args.tlog}: vehicle {vid}: {r.poses} poses replayed", flush=True)
            if viewers:
                rec.flush()
                print("sil view: replayed; Ctrl-C stops the viewer", flush=True)
                while not stop and all(v.proc.poll() is None for v in viewers):
                    stop.event.wait(0.2)
            return 0
        ready = (f"sil view: showing vehicle(s) {', '.join(map(str, ids))} from {source}"
                 + ("" if args.duration <= 0 else f" for {args.duration:g} s of sim time")
                 + "; Ctrl-C stops")
        alive = (lambda: all(v.proc.poll() is None for v in viewers))
        vehicles = live.run(args, rec, session, ids, stop, alive,
                            lambda shown: rec.send_blueprint(log.blueprint(shown), make_active=True),
                            lambda: print(ready, flush=True))
        for vid, v in sorted(vehicles.items()):
            print(f"sil view: vehicle {vid}: {v.truth} truth and {v.status} status samples, "
                  f"{v.dropped} dropped", file=sys.stderr, flush=True)
        dead = [v for v in viewers if v.proc.poll() is not None]
        if dead and not stop:
            print(f"sil view: the viewer exited (code {dead[0].proc.returncode}): {dead[0].why()}",
                  file=sys.stderr, flush=True)
            return 1
        return 0
    finally:
        if rec is not None:
            try:
                rec.flush(timeout_sec=10.0)
            finally:
                rec.disconnect()  # closes the file sink: writes the .rrd footer
        for v in viewers:
            v.stop()
        if session is not None:
            session.close()
