"""CPU placement of the processes: which CPUs a simulator/autopilot pair runs on.

Lockstep is a serial pipeline: the simulator publishes, the autopilot answers, the
simulator integrates, never both at once. Two CPUs buy nothing, and a wake-up that crosses
CPUs costs ~50 us per hop on a VM (docs/performance.md), so ``sil up`` puts each pair, and
the Zenoh I/O threads of both processes, on one CPU, pairs spread round-robin over the
CPUs this process may use.

The mask is set by the process itself (``--cpus`` of ``sil-sim`` / ``sil-autopilot`` /
``sil router``, applied first thing in ``main``): every thread started later (Zenoh's
runtime, the watchdog) inherits it, so there is no window in which a thread escapes, as
there would be if the launcher set the mask of a running child (Linux applies
``sched_setaffinity(pid)`` to one thread only).

Which CPUs count as allowed: the process's affinity mask (``taskset``, ``docker
--cpuset-cpus``, cgroup cpusets all show there), and of those no more than a cgroup CPU
quota (``docker --cpus 1.5``, cgroup v2 ``cpu.max``, v1 ``cpu.cfs_quota_us``) rounds up to:
with a quota, more CPUs than the quota add no capacity, only cross-CPU wake-ups.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

SUPPORTED = hasattr(os, "sched_setaffinity")  # Linux; macOS and Windows: placement is a no-op
HOWS = ("same", "split", "none")


class PlacementError(ValueError):
    """A CPU list that cannot be parsed or applied (one line for the user)."""


def parse_cpus(text: str) -> frozenset[int]:
    """A Linux CPU list ("0", "0-3", "0,2-3") -> the CPU ids."""
    out: set[int] = set()
    for part in text.replace(" ", "").split(","):
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            a, b = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise PlacementError(f"not a CPU list: {text!r} (e.g. 0 or 0-3,5)") from None
        if a < 0 or b < a:
            raise PlacementError(f"not a CPU list: {text!r} (e.g. 0 or 0-3,5)")
        out.update(range(a, b + 1))
    if not out:
        raise PlacementError(f"empty CPU list: {text!r}")
    return frozenset(out)


def format_cpus(cpus) -> str:
    """CPU ids -> the shortest Linux CPU list ("0-3,5")."""
    s = sorted(cpus)
    parts, i = [], 0
    while i < len(s):
        j = i
        while j + 1 < len(s) and s[j + 1] == s[j] + 1:
            j += 1
        parts.append(str(s[i]) if i == j else f"{s[i]}-{s[j]}")
        i = j + 1
    return ",".join(parts)


def _cgroup_v2_dirs() -> list[Path]:
    """This process's cgroup v2 directory and its ancestors (the limits of each apply)."""
    try:
        lines = Path("/proc/self/cgroup").read_text().splitlines()
    except OSError:
        return []
    rel = next((ln.split(":", 2)[2] for ln in lines if ln.startswith("0::")), None)
    if rel is None:
        return []
    root = Path("/sys/fs/cgroup")
    d = root / rel.lstrip("/")
    out = []
    while True:
        out.append(d)
        if d == root or root not in d.parents:
            return out
        d = d.parent


def cpu_quota(root: Path = Path("/sys/fs/cgroup")) -> float | None:
    """CPUs' worth of time the cgroups allow this process (1.5 = docker --cpus 1.5);
    None without a quota (or where cgroups cannot be read)."""
    limits = []
    dirs = _cgroup_v2_dirs() if root == Path("/sys/fs/cgroup") else [root]
    for d in dirs:
        try:
            quota, period = (d / "cpu.max").read_text().split()[:2]
        except (OSError, ValueError):
            continue
        if quota != "max" and float(period) > 0:
            limits.append(float(quota) / float(period))
    for v1 in (root / "cpu", root / "cpu,cpuacct"):  # cgroup v1 (as mounted in a container)
        try:
            quota = float((v1 / "cpu.cfs_quota_us").read_text())
            period = float((v1 / "cpu.cfs_period_us").read_text())
        except (OSError, ValueError):
            continue
        if quota > 0 and period > 0:
            limits.append(quota / period)
    return min(limits) if limits else None


def allowed_cpus() -> list[int]:
    """The CPUs to place pairs on: the affinity mask, at most ceil(quota) of them."""
    if not SUPPORTED:
        return list(range(os.cpu_count() or 1))
    cpus = sorted(os.sched_getaffinity(0))
    quota = cpu_quota()
    if quota is not None:
        cpus = cpus[:max(1, math.ceil(quota - 1e-9))]
    return cpus


def plan(pairs: int, how: str, cpus: list[int] | None = None) -> list[tuple[frozenset | None, frozenset | None]]:
    """(simulator CPUs, autopilot CPUs) of every pair; None = leave it to the kernel.

    ``same``: pair i on ``cpus[i mod n]``, both processes on that one CPU. ``split``: the
    simulator on ``cpus[2i mod n]``, the autopilot on the next one. ``none``: no pinning.
    Where the platform cannot pin, every entry is None.
    """
    if how not in HOWS:
        raise PlacementError(f"unknown placement {how!r} (one of {', '.join(HOWS)})")
    if how == "none" or not SUPPORTED:
        return [(None, None)] * pairs
    cpus = cpus if cpus is not None else allowed_cpus()
    n = len(cpus)
    out = []
    for i in range(pairs):
        if how == "same":
            c = frozenset({cpus[i % n]})
            out.append((c, c))
        else:
            out.append((frozenset({cpus[(2 * i) % n]}), frozenset({cpus[(2 * i + 1) % n]})))
    return out


def apply(cpus: frozenset[int]) -> None:
    """Pin this process to ``cpus``: every thread it has (a library may start one when it is
    imported: numpy's OpenBLAS does) and, inherited, every thread it starts later."""
    if not SUPPORTED:
        raise PlacementError("CPU pinning is not supported on this platform (Linux only)")
    allowed = os.sched_getaffinity(0)
    missing = sorted(set(cpus) - allowed)
    if missing:
        raise PlacementError(f"CPU {format_cpus(missing)} not available to this process "
                             f"(allowed: {format_cpus(allowed)})")
    os.sched_setaffinity(0, cpus)  # this thread first: what it starts from now on inherits it
    for task in Path("/proc/self/task").iterdir():
        try:
            os.sched_setaffinity(int(task.name), cpus)
        except OSError:  # the thread ended meanwhile
            continue


def thread_cpus(pid: int) -> dict[int, frozenset[int]]:
    """Allowed CPUs of every thread of process ``pid`` (Linux /proc), by thread id."""
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            for line in (task / "status").read_text().splitlines():
                if line.startswith("Cpus_allowed_list:"):
                    out[int(task.name)] = parse_cpus(line.split(":", 1)[1].strip())
        except OSError:  # the thread ended meanwhile
            continue
    return out
