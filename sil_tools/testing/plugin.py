"""pytest plugin ``sil``: the SIL stack as fixtures (registered by the ``pytest11`` entry point).

Fixtures: ``sil_stack`` (the stack of ``@pytest.mark.sil(...)``, up and ready),
``sil_stack_factory`` (more stacks, any options), ``sil_module_stack_factory`` (stacks a
module's tests share), ``sil_vehicle`` (a ground station for vehicle 1), ``sil_truth``
(vehicle 1's ground truth), ``sil_mavsdk`` (a connected MAVSDK ``System``, when ``mavsdk``
is installed). Options: ``--sil-speed``, ``--sil-keep-logs DIR``,
``--sil-connect URL``, ``--sil-wall-factor``. On failure the report gets a ``sil`` section
per stack: seed, command lines, each process's last output lines, tlogs, a truth summary.
See docs/testing.md.
"""

from __future__ import annotations

import atexit
import math
import re
import time
from pathlib import Path
from typing import Optional

import pytest


# The stack, the client and pymavlink load when a test first asks for a fixture (after the
# conftests ran), not at pytest's start-up: a run that uses none pays nothing, and a
# project's own conftest still chooses pymavlink's MAVLink version first.


def _api():
    from sil_tools.testing import stack, waits

    return stack, waits


STACKS = pytest.StashKey[list]()  # the stacks a test started, for its report
CONFIG = pytest.StashKey[object]()  # the test's @pytest.mark.sil options, validated
_LIVE: list = []  # every stack not yet stopped, stopped at exit whatever happens
URL = re.compile(r"^(udpin|udpout|udp|udpbcast|tcp|tcpin):[^:\s]+:(\d{1,5})$|^(/dev/\S+|COM\d+)(,\d+)?$")


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("sil", "SIL quadcopter stacks (sil-quad)")
    group.addoption("--sil-speed", type=float, default=None, metavar="S",
                    help="stack speed for tests whose @pytest.mark.sil gives none: sim s per wall s, "
                         "0 = as fast as possible (default: 0)")
    group.addoption("--sil-keep-logs", default=None, metavar="DIR",
                    help="keep every stack's process output, parameters, missions and tlogs in "
                         "DIR/<test>/ (default: pytest's tmp_path)")
    group.addoption("--sil-connect", default=None, metavar="URL",
                    help="attach to an external MAVLink vehicle (PX4/ArduPilot SITL, hardware) instead "
                         "of starting processes, e.g. udpin:0.0.0.0:14540; truth assertions are skipped")
    group.addoption("--sil-wall-factor", type=float, default=1.0, metavar="F",
                    help="scale the wall-clock safety nets of sim-time waits (default: 1)")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "sil(world=None, seed=0, speed=None, airframe=None, controller='backstepping', estimator=None, "
                   "vehicles=1, params={}, mission=None, sim_args=[], autopilot_args=[], up_args=[]): "
                   "the options of the test's SIL stack (those of `sil up`; docs/testing.md)")
    url = config.getoption("--sil-connect")
    if url is not None and not URL.match(url):
        raise pytest.UsageError(f"--sil-connect {url!r}: not a MAVLink connection URL (udpin:HOST:PORT, "
                                "udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a serial device "
                                "/dev/ttyX[,BAUD])")
    if url is not None and not 0 < int(URL.match(url).group(2) or 1) < 65536:
        raise pytest.UsageError(f"--sil-connect {url!r}: port must be 1..65535")
    speed = config.getoption("--sil-speed")
    if speed is not None and not (math.isfinite(speed) and speed >= 0):
        raise pytest.UsageError(f"--sil-speed {speed}: must be a finite number >= 0")
    factor = config.getoption("--sil-wall-factor")
    if not (math.isfinite(factor) and factor > 0):
        raise pytest.UsageError(f"--sil-wall-factor {factor}: must be a finite number > 0")


def pytest_report_header(config: pytest.Config) -> str:
    url = config.getoption("--sil-connect")
    if url:
        return f"sil: attached to {url} (no processes started, no ground truth)"
    speed = config.getoption("--sil-speed")
    keep = config.getoption("--sil-keep-logs")
    return (f"sil: stacks at speed {0 if speed is None else speed:g} unless marked, on leased ports; "
            f"logs {'kept in ' + keep if keep else 'in tmp_path'}")


def _config(item: pytest.Item):
    """The test's stack options: @pytest.mark.sil over --sil-speed over the defaults."""
    if CONFIG in item.stash:
        return item.stash[CONFIG]
    options: dict = {}
    for mark in reversed(list(item.iter_markers("sil"))):  # closest (function) mark wins
        if mark.args:
            raise _api()[0].SilUsageError("@pytest.mark.sil takes keyword arguments only, e.g. "
                                "@pytest.mark.sil(world='moderate', seed=3)")
        options.update(mark.kwargs)
    if "speed" not in options and item.config.getoption("--sil-speed") is not None:
        options["speed"] = item.config.getoption("--sil-speed")
    cfg = _api()[0].StackConfig.from_options("@pytest.mark.sil", **options)
    item.stash[CONFIG] = cfg
    return cfg


def _fail(message: str) -> None:
    """Fail the test with one line (outside any except block: no chained traceback)."""
    pytest.fail(message, pytrace=False)


def _usage(call, also=()):
    """Run ``call()``; a SilUsageError (or one of ``also``) becomes the message to fail with."""
    try:
        return call(), None
    except (_api()[0].SilUsageError, *also) as e:
        return None, str(e)


def pytest_runtest_setup(item: pytest.Item) -> None:
    if item.get_closest_marker("sil") is None:
        return
    _, error = _usage(lambda: _config(item))
    if error:
        _fail(error)


def _log_dir(request: pytest.FixtureRequest, tmp_path: Path, index: int) -> Path:
    keep = request.config.getoption("--sil-keep-logs")
    suffix = f"stack-{index}"
    if not keep:
        return tmp_path / suffix
    name = re.sub(r"[^\w.-]+", "_", request.node.nodeid).strip("_")[-120:]
    return Path(keep).resolve() / name / suffix


def _stop(stack) -> dict:
    if stack in _LIVE:
        _LIVE.remove(stack)
    return stack.stop()


def _factory(request: pytest.FixtureRequest, log_dir, started: list):
    """The factory of ``sil_stack_factory`` (one test's stacks) and ``sil_module_stack_factory``
    (a module's): yields it, then stops its stacks and fails on a process that died."""
    config = request.config
    url = config.getoption("--sil-connect")
    factor = config.getoption("--sil-wall-factor")
    own: list = []
    api, waits = _api()
    _check_mavlink2()

    def factory(link: Optional[str] = "api", *, truth: bool = True, order=None, **options):
        if link not in ("api", "gcs", None):
            _fail(f"sil_stack_factory: link={link!r}: 'api', 'gcs' or None")
        if "speed" not in options and config.getoption("--sil-speed") is not None:
            options["speed"] = config.getoption("--sil-speed")
        if options.get("gated") is None:  # gated unless MAVSDK or the test's own client flies it
            options["gated"] = link == "api"
        cfg, error = _usage(lambda: api.StackConfig.from_options("sil_stack_factory", **options))
        if error:
            _fail(error)
        if link is None and (cfg.params or cfg.mission is not None):
            _fail("sil_stack_factory(link=None): params and mission are preloaded by the plugin's ground "
                  "station, and link=None has none: set them with the test's own client")
        timing = waits.Timing(cfg.speed, factor)
        if url:
            if own:
                pytest.skip("--sil-connect attaches to one vehicle: this test starts more than one stack")
            if link is None:
                pytest.skip("--sil-connect attaches to a vehicle: this test drives its own stack's processes")
            stack = api.AttachedStack(url, timing, cfg, passive=(link == "gcs"))
        else:
            if cfg.vehicles > 1 and link == "gcs":
                pytest.fail("a MAVSDK System with several vehicles: sil_vehicle needs the API links",
                            pytrace=False)
            stack = api.Stack(cfg, log_dir=log_dir(len(own) + 1), timing=timing, truth=truth,
                              link=link or "api", label=f"stack {len(own) + 1}" if own else "stack")
        own.append(stack)
        started.append(stack)
        _LIVE.append(stack)

        def start():
            if order is not None or link is None:
                stack.start(list(order) if order is not None else None)
            if link is not None:
                stack.up()
            else:
                _wait_running(stack)
        _, error = _usage(start, also=(waits.FlightFailed,))  # e.g. a process died while starting
        if error:
            _stop(stack)
            _fail(error)
        return stack

    yield factory
    problems = []
    for stack in own:
        codes = _stop(stack)
        killed = getattr(stack, "killed", set())
        for name, code in codes.items():
            if code != 0 and name not in killed:
                how = ("did not shut down cleanly on SIGTERM" if name in getattr(stack, "stopped_running", set())
                       else "exited during the test")
                problems.append(f"{stack.label}: {name} {how} (exit code {code}); its last lines:\n    "
                                + "\n    ".join(stack.tail(name, 8)))
    if problems:
        pytest.fail("\n".join(problems), pytrace=False)


def _wait_running(stack) -> None:
    """``link=None``: until each started autopilot is running (a HEARTBEAT on its GCS link) with
    its simulator running too (the HEARTBEAT says the state stream is live, or that simulator
    has already ended its run): a stack stopped sooner would be killed in the middle of its
    start, not shut down. The GCS ports are free again when this returns."""
    from pymavlink import mavutil

    api, waits = _api()
    end = time.monotonic() + api.START_WALL_S * stack.timing.wall_factor
    for v in stack.ports:
        suffix = "" if len(stack.ports) == 1 else f"-{v.sysid}"
        autopilot, sim = stack.procs.get("autopilot" + suffix), stack.procs.get("simulator" + suffix)
        if autopilot is None:
            continue  # not started yet (``order``): the test starts it and waits itself
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{v.gcs}", source_system=254, source_component=191)
        try:
            while True:
                m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
                if m is not None and m.get_srcComponent() == 1 and (
                        sim is None or sim.poll() is not None or m.system_status != mavutil.mavlink.MAV_STATE_CRITICAL):
                    break
                if any(code != 0 for code in stack.dead().values()):
                    stack._check_alive("while starting")  # fails with that process's last words
                if autopilot.poll() is not None:
                    break  # it ran and ended (e.g. a scripted run): nothing left to wait for
                if time.monotonic() > end:
                    raise waits.FlightFailed(f"{stack.label}: vehicle {v.sysid} not running within "
                                             f"{api.START_WALL_S:g} s of wall time\n" + stack.describe())
        finally:
            conn.close()


@pytest.fixture
def sil_stack_factory(request: pytest.FixtureRequest, tmp_path: Path):
    """``factory(link="api", *, truth=True, order=None, **options) -> Stack``: start a stack
    with the options of ``sil up`` (world, seed, airframe, controller, vehicles, speed, params,
    mission, ...), wait until it is ready; stopped and reaped at teardown. ``link``: where the
    plugin's ground station listens ("api", "gcs" when MAVSDK owns the API link), or None: the
    test brings its own client (``sil_tools.testing.Gcs``, MAVProxy, a script), the processes
    are started (in ``order``, if given) and waited for only until they run, ungated;
    ``truth=False`` leaves the truth port to the test. With ``--sil-connect``: the external vehicle."""
    started: list = request.node.stash.setdefault(STACKS, [])
    yield from _factory(request, lambda i: _log_dir(request, tmp_path, i), started)


@pytest.fixture(scope="module")
def sil_module_stack_factory(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    """``sil_stack_factory`` for stacks a whole module's tests share (one start for many
    tests that do not disturb each other): stopped after the module's last test, and in the
    failure report of each of its tests."""
    started: list = request.node.stash.setdefault(STACKS, [])
    base = tmp_path_factory.mktemp(re.sub(r"[^\w.-]+", "_", request.node.name)[-60:])
    yield from _factory(request, lambda i: _log_dir(request, base, i), started)


@pytest.fixture
def sil_stack(request: pytest.FixtureRequest, sil_stack_factory):
    """The test's stack, as ``@pytest.mark.sil(...)`` and ``--sil-speed`` configure it."""
    cfg, error = _usage(lambda: _config(request.node))
    if error:
        _fail(error)
    link = "gcs" if "sil_mavsdk" in request.fixturenames else "api"
    options = {f: getattr(cfg, f) for f in _api()[0].StackConfig.names()}
    return sil_stack_factory(link=link, **options)


@pytest.fixture
def sil_vehicle(request: pytest.FixtureRequest, sil_stack):
    """A ground station for vehicle 1 (mavclient, the gcs_scripts' client, on sim time)."""
    if isinstance(sil_stack, _api()[0].AttachedStack) and "sil_mavsdk" in request.fixturenames:
        pytest.skip("--sil-connect gives one link: sil_vehicle and sil_mavsdk cannot share it")
    return sil_stack.vehicle(1)


@pytest.fixture
def sil_truth(request: pytest.FixtureRequest, sil_stack):
    """Vehicle 1's ground truth (with --sil-connect: its own estimate, assertions skipped)."""
    if isinstance(sil_stack, _api()[0].AttachedStack) and "sil_mavsdk" in request.fixturenames:
        pytest.skip("--sil-connect gives one link, MAVSDK's here: no truth nor estimate to read")
    return sil_stack.truth(1)


@pytest.fixture
def sil_mavsdk(request: pytest.FixtureRequest, sil_stack):
    """A MAVSDK ``System`` connected to vehicle 1's API link (``pip install mavsdk``, 4.x)."""
    mavsdk = pytest.importorskip("mavsdk", reason="sil_mavsdk needs MAVSDK: pip install mavsdk")
    from mavsdk import ComponentType, Configuration, Mavsdk

    if isinstance(sil_stack, _api()[0].AttachedStack):
        url = sil_stack.url  # pymavlink's syntax -> MAVSDK's
        if url.startswith(("/dev/", "COM")):
            device, _, baud = url.partition(",")
            target = f"serial://{device}:{baud or 57600}"
        else:
            kind, host, port = url.split(":")
            target = f"{kind}://{host}:{port}"
    else:
        target = f"udpin://127.0.0.1:{sil_stack.api_port}"
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        result = sdk.add_any_connection(target)
        if result != mavsdk.ConnectionResult.SUCCESS:
            pytest.fail(f"MAVSDK cannot connect to {target}: {result}", pytrace=False)
        system = sdk.first_autopilot(30.0 * sil_stack.timing.wall_factor)
        if system is None:
            pytest.fail(f"MAVSDK found no autopilot on {target} within 30 s", pytrace=False)
        yield system
    finally:
        sdk.destroy()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call):
    outcome = yield
    report = outcome.get_result()
    if not report.failed or report.when not in ("setup", "call"):
        return
    module = item.getparent(pytest.Module)
    stacks = item.stash.get(STACKS, []) + (module.stash.get(STACKS, []) if module is not None else [])
    if not stacks:
        return
    cfg = item.stash.get(CONFIG, None)
    rerun = f"rerun: pytest {item.nodeid!r}"
    url = item.config.getoption("--sil-connect")
    if url:
        rerun += f" --sil-connect {url}"
    elif cfg is not None:
        rerun += f"  (seed {cfg.seed} from its @pytest.mark.sil)"
    for stack in stacks:
        try:
            text = stack.describe()
        except Exception as e:  # a report must never hide the failure itself
            text = f"(no stack description: {e!r})"
        report.sections.append((f"sil: {stack.label}", f"{rerun}\n{text}"))


def _check_mavlink2() -> None:
    """The stacks speak MAVLink 2; pymavlink picks its version once, when first imported."""
    import os
    import sys

    mod = sys.modules.get("pymavlink.mavutil")
    if mod is None:
        os.environ.setdefault("MAVLINK20", "1")
    elif getattr(mod.mavlink, "WIRE_PROTOCOL_VERSION", "2.0") != "2.0":
        _fail("pymavlink was imported in MAVLink 1 mode before the sil plugin could choose "
              "MAVLink 2: set MAVLINK20=1 in the environment (or before importing pymavlink)")


def pytest_keyboard_interrupt(excinfo) -> None:
    _stop_all()


def pytest_unconfigure(config: pytest.Config) -> None:
    _stop_all()


def _stop_all() -> None:
    for stack in list(_LIVE):
        try:
            _stop(stack)
        except Exception:
            pass


atexit.register(_stop_all)
