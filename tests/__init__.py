"""The test suite; ``ROOT`` is the repository's top directory (the tests run its scripts and files)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
