"""The forms of the aerodynamic friction torque the plant offers (``sil-sim --friction``), in a
module of their own: the command line lists them without loading the plant's compiled kernels."""

from enum import Enum


class Friction(str, Enum):
    """Form of the aerodynamic friction torque (docs/model.md "Correction 2 (friction torque)")."""

    QUADRATIC = "quadratic"  # -Ca w|w|: always opposes the rotation (default)
    PAPER = "paper"  # -Ca w^2: as printed in eq. 11, opposes positive rotation only
