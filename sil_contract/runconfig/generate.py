"""Parsers and command lines generated from the declaration (:mod:`.options`).

- :func:`add_arguments` / :func:`parser`: a command's argparse parser (``sil-sim``,
  ``sil-autopilot``, ``sil up``), or any subset of the declared options for another tool;
- :func:`parse`: a command line checked against the declaration without starting anything,
  :class:`OptionError` for a bad option or value;
- :func:`argv`: values back to the command line that parses to them (the launcher's child
  command lines, the compose file's commands, the pytest plugin's ``sil up`` options);
- :func:`validate`: typed values (e.g. a test's stack options) checked the same way.

Choices that belong to a process (the controllers of ``autopilot.control.registry``, the
friction forms of ``simulator.plant``) are declared there and ``supplied`` by the caller as
``{name: (choices, default)}``: this floor may not import the processes.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, Iterable, Mapping, NoReturn, Optional

from sil_contract.runconfig.options import BY_DEST, BY_NAME, COMMANDS, PROGS, Option, taken_by
from sil_contract.runconfig.values import OptionError, Value

Supplied = Optional[Mapping[str, tuple]]


def fail(prog: str, message: str) -> NoReturn:
    """Print ``prog: error: message`` as one line on stderr and exit with code 2."""
    message = " ".join(part.strip() for part in str(message).splitlines() if part.strip())
    print(f"{prog}: error: {message}", file=sys.stderr)  # one line, even for Zenoh's errors
    raise SystemExit(2)


class Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr (no usage dump), exit code 2; with
    ``raising=True`` they raise :class:`OptionError` instead (checking without exiting)."""

    def __init__(self, *args, raising: bool = False, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.raising = raising

    def error(self, message: str) -> NoReturn:
        if self.raising:
            raise OptionError(message)
        fail(self.prog, f"{message} (see {self.prog} --help)")


def argtype(value: Value):
    """``value.parse`` as an argparse type (its ValueError becomes argparse's one-line error)."""
    def parse(text: str):
        try:
            return value.parse(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    parse.__name__ = value.name  # argparse names the type in its messages
    return parse


def _choices(o: Option, supplied: Supplied) -> tuple[Optional[tuple], Any]:
    if o.choices == ():
        if not supplied or o.name not in supplied:
            raise KeyError(f"--{o.name}: its choices are supplied by the process that owns them")
        choices, default = supplied[o.name]
        return tuple(choices), default
    return o.choices, None


def add_option(p: argparse.ArgumentParser, o: Option, command: str, supplied: Supplied = None) -> None:
    choices, default = _choices(o, supplied)
    default = o.default_for(command) if default is None else default
    kw: dict[str, Any] = {"help": o.help_for(command), "default": default}
    if o.flag:
        kw["action"] = "store_true"
    else:
        kw["action"] = "append" if o.repeat else "store"
        if choices is not None:
            kw["choices"] = list(choices)
        else:
            kw["type"] = argtype(o.value)
        if o.metavar:
            kw["metavar"] = o.metavar
    p.add_argument("--" + o.name, **kw)


def add_arguments(p: argparse.ArgumentParser, command: str, supplied: Supplied = None,
                  names: Optional[Iterable[str]] = None) -> None:
    """Add ``command``'s declared options to ``p`` (only ``names``, if given, with the help
    ``command`` reads)."""
    opts = taken_by(command) if names is None else tuple(BY_NAME[n] for n in names)
    for o in opts:
        add_option(p, o, command, supplied)


def parser(command: str, description: str = "", supplied: Supplied = None, prog: Optional[str] = None,
           raising: bool = False) -> Parser:
    """The complete parser of ``command`` (``SIM``, ``AUTOPILOT`` or ``UP``)."""
    if command not in COMMANDS:
        raise KeyError(f"unknown command {command!r} (one of {', '.join(COMMANDS)})")
    p = Parser(prog=prog or PROGS[command], description=description or None, raising=raising,
               add_help=not raising)  # checking: --help is no run option (and prints nothing)
    add_arguments(p, command, supplied)
    return p


def parse(command: str, words: Iterable[str], supplied: Supplied = None) -> argparse.Namespace:
    """``words`` parsed as ``command``'s options; :class:`OptionError` names what is wrong."""
    words = [str(w) for w in words]
    try:
        return parser(command, supplied=supplied, raising=True).parse_args(words)
    except OptionError as e:
        raise OptionError(f"{PROGS[command]}: {e}") from None


def word(o: Option, value: Any) -> str:
    """One value as its command-line word (a ``str`` is taken as already written, e.g. a
    compose file's ``${VARIABLE:-default}``); OptionError for a value of the wrong type."""
    if isinstance(value, str):
        return value
    try:
        return o.value.format(value)
    except (TypeError, ValueError):
        raise OptionError(f"argument --{o.name}: not a {o.value.name} value: {value!r}") from None


def argv(command: str, values: Mapping[str, Any]) -> list[str]:
    """The command-line words that give ``values`` (by dest, in their order) to ``command``;
    ``None`` and a false switch are left out (the default applies)."""
    out: list[str] = []
    for dest, value in values.items():
        o = BY_DEST.get(dest)
        if o is None or command not in o.takes:
            raise OptionError(f"{PROGS.get(command, command)}: no option --{dest.replace('_', '-')}")
        if value is None or value is False:
            continue
        if o.flag:
            if value is not True:
                raise OptionError(f"--{o.name} is a switch: True or False, got {value!r}")
            out.append("--" + o.name)
        elif o.repeat:
            items = [value] if isinstance(value, str) else list(value)
            for item in items:
                out += ["--" + o.name, word(o, item)]
        else:
            out += ["--" + o.name, word(o, value)]
    return out


def forwarded(child: str, args: Any) -> dict[str, Any]:
    """What ``sil up`` (options ``args``) hands unchanged to ``child``, by dest."""
    return {o.dest: getattr(args, o.dest) for o in taken_by(child) if o.forward and "up" in o.takes}


def validate(command: str, values: Mapping[str, Any], supplied: Supplied = None) -> argparse.Namespace:
    """Typed ``values`` checked by the declaration: :class:`OptionError` for a bad one."""
    return parse(command, argv(command, values), supplied)
