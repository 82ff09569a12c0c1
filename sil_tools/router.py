"""``sil router``: a Zenoh router in this Python process (what ``zenohd`` does)."""

from __future__ import annotations

import json

from sil_contract import runconfig
from sil_contract.bus import link


def register(sub) -> None:
    router = sub.add_parser("router", help="run a Zenoh router (for multi-host or many-vehicle setups)",
                            description="A Zenoh router in this Python process (what `zenohd` does), "
                                        "for deployments without the eclipse/zenoh image.")
    router.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help="endpoint to listen on (repeatable; default: the --zenoh-config file's, "
                             "else tcp/127.0.0.1:7447)")
    router.add_argument("--zenoh-config", metavar="FILE",
                        help="Zenoh JSON5 config to start from (TLS, authentication: docs/zenoh.md)")
    runconfig.add_arguments(router, runconfig.SIM, names=("cpus", "log-level"))  # as every process
    router.set_defaults(run=main)


def main(args) -> int:
    runconfig.apply_cpus("sil router", args.cpus)  # first (e.g. the CPU of the one pair it serves)
    import zenoh  # here, not at import: `sil --help` stays light

    runconfig.setup_logging(args.log_level, "router")
    runconfig.check_zenoh_config("sil router", args.zenoh_config)
    # --listen wins over the --zenoh-config file's listen endpoints, which win over the default
    listen = args.listen or [f"tcp/127.0.0.1:{runconfig.DEFAULT_ZENOH_PORT}"]
    explicit = frozenset({"mode"} | ({"listen"} if args.listen else set()))
    if not args.listen and args.zenoh_config and "listen/endpoints" in link.config_file_keys(args.zenoh_config):
        listen = json.loads(zenoh.Config.from_file(args.zenoh_config).get_json("listen/endpoints"))
    stop = runconfig.StopFlag()
    session = runconfig.open_zenoh("sil router", f"cannot listen on {listen}", listen=listen, mode="router",
                                   base_file=args.zenoh_config, explicit=explicit)
    with session:
        print(f"zenoh router listening on {', '.join(listen)}; Ctrl-C stops it", flush=True)
        stop.event.wait()
    return 0
