"""One run configuration: every option of ``sil up``, ``sil-sim`` and ``sil-autopilot``
declared once (:mod:`.options`), the parsers and command lines generated from it
(:mod:`.generate`), its value types (:mod:`.values`) and what a process does with its
options at start (:mod:`.process`). The command-line conventions every tool follows live
here too: a usage error is one line on stderr and exit code 2, never a traceback.

``from sil_contract import runconfig`` gives all of it.
"""

from sil_contract.runconfig.generate import (Parser, add_arguments, add_option, argtype, argv, fail, forwarded,
                                             parse, parser, validate)
from sil_contract.runconfig.options import (ALL, AUTOPILOT, BOTH, BY_DEST, BY_NAME, COMMANDS, CONTROL_PERIOD_S,
                                            CONTROL_RATE_HZ, DEFAULT_API_BIND_PORT, DEFAULT_API_PORT,
                                            DEFAULT_GCS_BIND_PORT, DEFAULT_GCS_PORT, DEFAULT_HOME,
                                            DEFAULT_SPIN_US, DEFAULT_TRUTH_PORT, DEFAULT_ZENOH_PORT, MODULES,
                                            OPTIONS, PACE_QUANTUM_MS, PHYSICS_RATE_HZ, PROGS, SIM, UP, Option,
                                            taken_by)
from sil_contract.runconfig.process import (StopFlag, apply_cpus, check_file_arg, check_zenoh_config, open_zenoh,
                                            settle, setup_logging)
from sil_contract.runconfig.values import CliError, OptionError, Value, whole

from sil_contract.runconfig import values as _values

# argparse types for the other tools' own options, with the same one-line messages
port = argtype(_values.PORT)
vehicle_id = argtype(_values.VEHICLE_ID)
non_negative_float = argtype(_values.FLOAT)
positive_float = argtype(_values.POSITIVE)


def whole_number(lo: int, hi: int, what: str = "value"):
    """An argparse type: a whole number ``lo..hi``, refused in one line otherwise."""
    return argtype(whole(lo, hi, what))
