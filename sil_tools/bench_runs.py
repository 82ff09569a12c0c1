"""The runs a bench file keeps: one per machine, each labelled (pure: no process, no clock).

``sil bench --json FILE`` adds its run to FILE: a run of a machine with the same label
replaces that machine's earlier run, a new label is appended, so docs/bench.json (and the
docs/performance.md rendered from it) holds every machine it was generated on, each judged
against its own floor. A file written before runs were labelled (one run, no ``runs``
list) reads as that one run, labelled from its machine.
"""

from __future__ import annotations

import json
from pathlib import Path


class BenchFileError(ValueError):
    """A file that is not a bench file (one line, for the CLI)."""


def label(machine: dict) -> str:
    """A machine's label: the one given (``sil bench --label``), else CPU, CPU count, whether
    it is a VM, and the kernel (the same VM image on another host type changes the CPU)."""
    if machine.get("label"):
        return machine["label"]
    virt = machine.get("virtualization", "")
    kind = "VM" if "VM" in virt else "container" if "container" in virt else "bare metal"
    return f"{machine.get('cpu_model', '?')}, {machine.get('cpus', '?')} CPUs, {kind}, Linux {machine.get('kernel', '?')}"


def runs(data: dict) -> list[dict]:
    """The runs of a bench file's content, each with ``machine.label`` set."""
    if not isinstance(data, dict):
        raise BenchFileError("not a bench file (expected a JSON object)")
    items = data["runs"] if "runs" in data else [data]
    if not isinstance(items, list) or not all(isinstance(r, dict) and isinstance(r.get("machine"), dict)
                                              for r in items):
        raise BenchFileError("not a bench file (every run needs its machine)")
    out = []
    for r in items:
        m = dict(r["machine"])
        m["label"] = label(m)
        out.append({**r, "machine": m})
    return out


def merge(data: dict | None, run: dict) -> dict:
    """The bench file's content with ``run`` in it: replacing the run of the same machine
    label, else appended."""
    new = runs({"runs": [run]})[0]
    old = runs(data) if data is not None else []
    key = new["machine"]["label"]
    if any(r["machine"]["label"] == key for r in old):
        return {"runs": [new if r["machine"]["label"] == key else r for r in old]}
    return {"runs": old + [new]}


def load(path: str | Path, missing_ok: bool = False) -> dict | None:
    """A bench file's content (None: it does not exist and ``missing_ok``); BenchFileError
    with one line for anything else that is wrong with it."""
    p = Path(path)
    if missing_ok and not p.exists():
        return None
    try:
        data = json.loads(p.read_text())
    except OSError as e:
        raise BenchFileError(f"cannot read {path}: {e.strerror or e}") from None
    except ValueError as e:
        raise BenchFileError(f"cannot read {path}: not JSON ({e})") from None
    try:
        runs(data)
    except BenchFileError as e:
        raise BenchFileError(f"cannot read {path}: {e}") from None
    return data
