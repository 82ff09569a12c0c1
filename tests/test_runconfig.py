"""The run configuration (sil_contract/runconfig/): every option of sil up, sil-sim and
sil-autopilot is declared once, and the processes' parsers, sil up's parser, the launcher's
child command lines, the compose file's commands and the pytest plugin's checks all come
from that declaration. Pure: no process is started here."""

from __future__ import annotations

import re
import subprocess

import pytest
import yaml

import autopilot.__main__ as ap_main
import simulator.__main__ as sim_main
from sil_contract import runconfig as rc
from sil_contract.runconfig import values as v
from sil_tools import compose, launcher
from sil_tools.testing import stack as stack_mod
from sil_tools.testing.stack import SilUsageError, Stack, StackConfig
from simulator.world import World

PARSERS = {rc.SIM: sim_main.build_parser, rc.AUTOPILOT: ap_main.build_parser, rc.UP: lambda: _up_parser()}


def _up_parser():
    p = rc.Parser(prog="sil up")
    launcher.add_arguments(p)
    return p


# a value other than the default for each value type (and the choices: the last one)
EXAMPLES = {v.PORT: 12345, v.VEHICLE_ID: 7, v.FLOAT: 0.125, v.POSITIVE: 2.5, v.INT: -3, v.TEXT: "some-text",
            v.HOME: (10.5, -20.25, 100.0), v.WIND: (1.5, -2.0, 0.25), v.CPUS: frozenset({0})}


def _example(o: rc.Option, command: str):
    if o.flag:
        return True
    if o.choices == ():
        value = list(PARSERS[command]()._option_string_actions["--" + o.name].choices)[-1]
    elif o.choices:
        value = o.choices[-1]
    elif o.name == "vehicles":
        value = 3
    else:
        value = EXAMPLES[o.value]
    return [value, "second"] if o.repeat else value


def _declared_flags(parser) -> set[str]:
    return {s for a in parser._actions for s in a.option_strings if s.startswith("--") and s != "--help"}


@pytest.mark.parametrize("command", rc.COMMANDS)
def test_each_parser_has_exactly_the_declared_options(command):
    parser = PARSERS[command]()
    assert _declared_flags(parser) == {"--" + o.name for o in rc.taken_by(command)}
    parser.format_help()  # every help text formats (its %(default)s and the like)
    for o in rc.taken_by(command):
        action = parser._option_string_actions["--" + o.name]
        assert action.help == o.help_for(command)
        if o.choices != ():  # supplied defaults are the owner's (checked below)
            assert action.default == o.default_for(command), o.name


@pytest.mark.parametrize("command", rc.COMMANDS)
def test_every_option_round_trips_through_its_command_line(command):
    values = {o.dest: _example(o, command) for o in rc.taken_by(command)}
    words = rc.argv(command, values)
    parsed = vars(PARSERS[command]().parse_args(words))
    assert parsed == values
    assert vars(rc.parse(command, words, stack_mod.SUPPLIED[command])) == values  # the checking parser too


def test_supplied_choices_are_the_owners():
    from autopilot.control import registry
    from simulator.plant import Friction
    ap, sim, up = ap_main.build_parser(), sim_main.build_parser(), _up_parser()
    for p in (ap, up):
        action = p._option_string_actions["--controller"]
        assert tuple(action.choices) == registry.NAMES and action.default == registry.DEFAULT
    action = sim._option_string_actions["--friction"]
    assert action.choices == [f.value for f in Friction] and action.default == Friction.QUADRATIC.value


def test_every_sil_up_option_a_child_takes_is_forwarded_or_made_per_vehicle():
    for child in (rc.SIM, rc.AUTOPILOT):
        for o in rc.taken_by(child):
            if rc.UP in o.takes:
                assert o.forward != (o.dest in launcher.PER_VEHICLE), o.name
    for dest in launcher.PER_VEHICLE:
        assert rc.UP in rc.BY_DEST[dest].takes and rc.BY_DEST[dest].takes - {rc.UP}, dest


def test_the_launchers_child_command_lines_give_each_child_the_sil_up_values():
    up = {o.dest: _example(o, rc.UP) for o in rc.taken_by(rc.UP)}
    up.update(vehicles=2, zenoh_connect=None, pin="split")  # peer to peer: ports counted up
    up.update({f"{role}_port": 20000 + 10 * n for n, role in enumerate(("gcs", "api", "gcs_bind", "api_bind", "truth",
                                                                          "zenoh"))})
    args = _up_parser().parse_args(rc.argv(rc.UP, up))
    cmds = launcher.child_commands(args)
    assert sorted(cmds) == ["autopilot-1", "autopilot-2", "simulator-1", "simulator-2"]
    for name, cmd in cmds.items():
        child = rc.SIM if name.startswith("simulator") else rc.AUTOPILOT
        k = int(name[-1]) - 1
        assert cmd[1:3] == ["-m", rc.MODULES[child]]
        got = vars(PARSERS[child]().parse_args(cmd[3:]))
        for o in rc.taken_by(child):
            if o.forward:
                assert got[o.dest] == up[o.dest], (name, o.name)
        assert got["vehicle_id"] == k + 1 and got["zenoh_port"] == up["zenoh_port"] + k
        assert got["cpus"] is not None  # --pin split: one CPU each
        if child == rc.SIM:
            assert got["seed"] == up["seed"] + k and got["truth_port"] == up["truth_port"] + k
            assert got["stats_file"] == (up["stats_file"] if k == 0 else None)
        else:
            assert (got["gcs_port"], got["api_port"]) == (up["gcs_port"], up["api_port"] + k)
            assert (got["gcs_bind_port"], got["api_bind_port"]) == (up["gcs_bind_port"] + k, up["api_bind_port"] + k)
            assert got["data_dir"].endswith(f"vehicle-{k + 1}")
    routed = launcher.child_commands(_up_parser().parse_args(["--zenoh-connect", "tcp/r:7447"]))
    for cmd in routed.values():
        assert cmd.count("--zenoh-connect") == 1 and "--zenoh-port" not in cmd


def _resolve(word: str) -> str:
    """A compose word with its ${VARIABLE:-default} replaced by the default."""
    return re.sub(r"\$\{[A-Z_0-9]+:-([^}]*)\}", r"\1", word)


def test_the_compose_commands_come_from_the_declaration():
    services = yaml.safe_load(compose.render(3, host_cpus=2))["services"]
    for i in (1, 2, 3):
        for child in (rc.SIM, rc.AUTOPILOT):
            cmd = services[f"{child}-{i}"]["command"]
            assert cmd[0] == rc.PROGS[child]
            got = vars(PARSERS[child]().parse_args([_resolve(w) for w in cmd[1:]]))
            assert got["vehicle_id"] == i and got["zenoh_connect"] == [compose.ROUTER]
            if child == rc.SIM:
                assert got["truth_port"] == rc.DEFAULT_TRUTH_PORT + i - 1 and got["speed"] == 1.0
            else:
                assert (got["api_port"], got["api_bind_port"], got["gcs_bind_port"]) == \
                    (rc.DEFAULT_API_PORT + i - 1, rc.DEFAULT_API_BIND_PORT + i - 1, rc.DEFAULT_GCS_BIND_PORT + i - 1)


def test_argv_refuses_an_option_the_command_does_not_take():
    with pytest.raises(rc.OptionError, match="sil-autopilot: no option --truth-rate"):
        rc.argv(rc.AUTOPILOT, {"truth_rate": 50.0})
    with pytest.raises(rc.OptionError, match="--speed: not a non_negative_float value"):
        rc.argv(rc.UP, {"speed": [1]})


@pytest.mark.parametrize("options,match", [
    ({"speed": -1}, "sil up: argument --speed: must be a finite number >= 0"),
    ({"speed": "fast"}, "sil up: argument --speed: not a number"),
    ({"vehicles": 0}, "sil up: argument --vehicles: vehicles must be 1..254, got 0"),
    ({"controller": "lqr"}, "sil up: argument --controller: invalid choice: 'lqr'"),
    ({"api_port": 70000}, "sil up: argument --api-port: port must be 0..65535, got 70000"),
    ({"log_level": "LOUD"}, "sil up: argument --log-level: invalid choice"),
    ({"up_args": ["--pin", "sideways"]}, "sil up: argument --pin: invalid choice: 'sideways'"),
    ({"sim_args": ["--wind", "1,2"]}, "sil-sim: argument --wind: expected N,E,D"),
    ({"sim_args": ["--friction", "none"]}, "sil-sim: argument --friction: invalid choice: 'none'"),
    ({"autopilot_args": ["--home", "1,2"]}, "sil-autopilot: argument --home: expected LAT,LON,ALT"),
    ({"autopilot_args": ["--no-such-flag"]}, "sil-autopilot: unrecognized arguments: --no-such-flag"),
    ({"sim_args": ["--help"]}, "sil-sim: unrecognized arguments: --help"),
])
def test_the_plugin_refuses_a_bad_option_without_starting_a_process(monkeypatch, capsys, options, match):
    def no_process(*a, **kw):
        raise AssertionError("a process was started")
    monkeypatch.setattr(subprocess, "Popen", no_process)
    with pytest.raises(SilUsageError, match=re.escape("@pytest.mark.sil: " + match)) as e:
        StackConfig.from_options("@pytest.mark.sil", **options)
    assert "\n" not in str(e.value)
    with pytest.raises(SilUsageError, match=re.escape(match)):
        Stack(**options)
    assert capsys.readouterr() == ("", "")  # nothing printed, nothing scraped


def test_stack_config_fields_are_sil_up_options():
    cfg = StackConfig()
    for dest in cfg.up_values():
        assert rc.UP in rc.BY_DEST[dest].takes, dest
    for dest in ("seed", "vehicles", "log_level", "world", "airframe"):
        assert getattr(cfg, dest) == rc.BY_DEST[dest].default_for(rc.UP), dest
    assert cfg.controller is None  # the autopilot's own default (registry.DEFAULT) flies
    assert cfg.speed == 0.0  # the one deliberate difference: tests fly as fast as possible
    words = StackConfig(speed=2.5, seed=4, world="moderate", api_port=15000).up_argv()
    args = _up_parser().parse_args(words)
    assert (args.speed, args.seed, args.world, args.api_port) == (2.5, 4, "moderate", 15000)


def test_the_rates_are_declared_once():
    assert rc.CONTROL_PERIOD_S == 0.004 and rc.CONTROL_RATE_HZ * rc.CONTROL_PERIOD_S == 1.0
    w = World(__import__("sil_contract.airframe", fromlist=["load"]).load())
    assert (w.physics_rate, w.control_rate) == (rc.PHYSICS_RATE_HZ, rc.CONTROL_RATE_HZ)
    sim = sim_main.build_parser().parse_args([])
    assert (sim.physics_rate, sim.control_rate) == (rc.PHYSICS_RATE_HZ, rc.CONTROL_RATE_HZ)


@pytest.mark.parametrize("value,word", [(1.0, "1"), (0.25, "0.25"), (0.1 + 0.2, repr(0.1 + 0.2)), (1e20, "1e+20")])
def test_float_words_are_short_and_exact(value, word):
    assert v.FLOAT.format(value) == word and v.FLOAT.parse(word) == value



def test_a_sigterm_while_the_process_exits_by_itself_does_not_kill_it():
    """After ``StopFlag.stopping()`` (the end of sil-sim's and sil-autopilot's main) SIGTERMs
    sent while the interpreter exits are ignored: Python restores a signal's default action
    as it finalizes, so a supervisor's stop of a process already exiting by itself
    (``--duration`` over) read as a crash (exit -15; without ``stopping()`` every one of 15
    such runs died so)."""
    import signal
    import sys
    import time
    code = ("import zenoh\n"
            "from sil_contract.runconfig import StopFlag\n"
            "stop = StopFlag()\n"
            "zenoh.open(zenoh.Config()).close()\n"
            "stop.stopping()\n"
            "print('done', flush=True)\n")
    for _ in range(3):
        p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
        assert p.stdout.readline() == "done\n"
        end = time.monotonic() + 60
        while p.poll() is None and time.monotonic() < end:  # a SIGTERM every 0.5 ms until it is gone
            p.send_signal(signal.SIGTERM)
            time.sleep(0.0005)
        p.stdout.close()
        assert p.wait(timeout=10) == 0
