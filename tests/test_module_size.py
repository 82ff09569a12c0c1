"""No module of the two processes or the contract is over 450 lines (docs/architecture.md).

A module that grows past this does more than one thing: split it by concern (as the bus,
the commander and the mode tasks were split) rather than raise the limit.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("autopilot", "simulator", "sil_contract", "sil_runtime")
LIMIT = 450


def modules_over(root: Path, packages=PACKAGES, limit: int = LIMIT) -> list[str]:
    """``path: N lines`` for every ``.py`` file under ``packages`` with more than ``limit`` lines."""
    out = []
    for pkg in packages:
        for path in sorted((root / pkg).rglob("*.py")):
            if "__pycache__" in path.parts:
                continue
            n = len(path.read_text(encoding="utf-8").splitlines())
            if n > limit:
                out.append(f"{path.relative_to(root).as_posix()}: {n} lines")
    return out


def test_the_size_check_counts_lines(tmp_path):
    (tmp_path / "autopilot" / "sub").mkdir(parents=True)
    (tmp_path / "autopilot" / "small.py").write_text("x = 1\n" * LIMIT)
    (tmp_path / "autopilot" / "sub" / "big.py").write_text("x = 1\n" * (LIMIT + 1))
    assert modules_over(tmp_path, ("autopilot",)) == [f"autopilot/sub/big.py: {LIMIT + 1} lines"]


def test_no_module_is_over_450_lines():
    over = modules_over(ROOT)
    assert not over, f"modules over {LIMIT} lines (split them by concern):\n" + "\n".join(over)
