"""Where the runs fly: local worker processes, or a Ray cluster. Both call the same pure
:func:`~sil_tools.lab.campaign.runs.fly_run`, so a run's row does not depend on the engine.

- :func:`run_local`: ``jobs`` worker processes, one run each at a time over a pipe. A worker
  that dies (killed, out of memory) costs only the run it was flying: that run is flown again
  by a fresh worker, up to ``MAX_ATTEMPTS``; after that its row says ``worker died``.
- :func:`run_ray`: Ray tasks (``max_retries`` for dead workers, never for a run's own
  exception, which is in its row anyway), a bounded window of tasks in flight so progress
  and Ctrl-C stay prompt. ``address``: ``local`` starts a private Ray on this machine with
  ``jobs`` CPUs; ``auto`` joins the cluster on this machine; ``HOST:PORT`` joins that one.

Both call ``on_row(row)`` in the driver as each run lands (the store appends it there) and
stop early when ``stop()`` turns true.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import socket
import sys
import time
from multiprocessing.connection import wait

from sil_tools.lab.campaign.runs import fly_run
from sil_tools.lab.campaign.spec import Campaign, CampaignError

MAX_ATTEMPTS = 3


class Progress:
    """``1234/10000 runs  success 93.1 %  crashes 41  errors 0  2.1 runs/s  ETA 1:09:40`` on stderr:
    rewritten in place on a terminal, a new line every 5 % (and at the end) otherwise."""

    def __init__(self, total: int, done: int = 0, ok: int = 0, stream=None, label: str = ""):
        self.total, self.done, self.ok = total, done, ok
        self.new = self.crashes = self.errors = 0
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.monotonic()
        self.label = label
        self._last_pct = -1
        self._last_t = 0.0

    def line(self) -> str:
        el = time.monotonic() - self.t0
        rate = self.new / el if el > 0 else 0.0
        left = self.total - self.done
        eta = left / rate if rate > 0 else math.inf
        eta_s = "--:--" if not math.isfinite(eta) else time.strftime("%H:%M:%S", time.gmtime(eta))
        succ = f"{100.0 * self.ok / self.done:5.1f} %" if self.done else "  -  "
        return (f"{self.label}{self.done}/{self.total} runs  success {succ}  crashes {self.crashes}  "
                f"errors {self.errors}  {rate:.2f} runs/s  ETA {eta_s}")

    def update(self, row: dict | None = None) -> None:
        if row is not None:
            self.done += 1
            self.new += 1
            self.ok += bool(row.get("success"))
            self.crashes += bool(row.get("crashed"))
            self.errors += bool(row.get("error"))
        now = time.monotonic()
        if self.tty:
            if now - self._last_t >= 0.2 or self.done == self.total:
                self._last_t = now
                print("\r" + self.line() + "\x1b[K", end="", file=self.stream, flush=True)
            return
        pct = int(20 * self.done / self.total) if self.total else 20
        if pct != self._last_pct:
            self._last_pct = pct
            print(self.line(), file=self.stream, flush=True)

    def end(self) -> None:
        if self.tty:
            print("\r" + self.line() + "\x1b[K", file=self.stream, flush=True)


def _died(c: Campaign, i: int, attempt: int, why: str) -> dict:
    return {"index": i, "attempt": attempt, "success": False, "error": why, "wall_s": 0.0,
            "worker": socket.gethostname()}


# --- local worker processes --------------------------------------------------------------

def _worker(c: Campaign, conn) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver stops us
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        i, attempt = job
        conn.send(fly_run(c, i, attempt))


class _Slot:
    def __init__(self, ctx, c: Campaign):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker, args=(c, child), daemon=True)
        self.proc.start()
        child.close()
        self.job = None  # (index, attempt) in the air


def run_local(c: Campaign, indices: list[int], jobs: int, on_row, stop=lambda: False,
              on_start=None) -> None:
    """Fly ``indices`` on ``jobs`` local processes; ``on_start(index, pid)`` is a test hook."""
    ctx = mp.get_context("spawn")  # no fork of a driver that may hold threads (Ray, Zenoh)
    queue = [(i, 1) for i in reversed(indices)]
    slots = [_Slot(ctx, c) for _ in range(max(1, min(jobs, len(indices))))]
    try:
        while (queue or any(s.job for s in slots)) and not stop():
            for s in slots:
                if s.job is None and queue:
                    s.job = queue.pop()
                    s.conn.send(s.job)
                    if on_start is not None:
                        on_start(s.job[0], s.proc.pid)
            ready = wait([s.conn for s in slots if s.job] + [s.proc.sentinel for s in slots if s.job],
                         timeout=0.5)
            for k, s in enumerate(slots):
                if s.job is None:
                    continue
                if s.conn in ready:
                    try:
                        row = s.conn.recv()
                    except (EOFError, OSError):
                        row = None
                    if row is not None:
                        s.job = None
                        on_row(row)
                        continue
                if s.proc.sentinel in ready or not s.proc.is_alive():
                    i, attempt = s.job
                    s.conn.close()
                    s.proc.join(1.0)
                    slots[k] = _Slot(ctx, c)  # a fresh worker for the rest
                    if attempt < MAX_ATTEMPTS:
                        queue.append((i, attempt + 1))
                    else:
                        on_row(_died(c, i, attempt, f"worker died {attempt} times (exit {s.proc.exitcode})"))
    finally:
        for s in slots:
            try:
                s.conn.send(None)
            except OSError:
                pass
        end = time.monotonic() + 2.0
        for s in slots:
            s.proc.join(max(0.0, end - time.monotonic()))
            if s.proc.is_alive():  # flying a run we no longer wait for (Ctrl-C)
                s.proc.terminate()
                s.proc.join(2.0)
            if s.proc.is_alive():
                s.proc.kill()
                s.proc.join()


# --- Ray ------------------------------------------------------------------------------------

def _loopback(address: str) -> bool:
    host = address.rsplit(":", 1)[0]
    return address in ("local", "auto") or host in ("127.0.0.1", "localhost", "::1", "[::1]")


def ray_env(address: str) -> None:
    """Environment Ray needs before its import: no usage stats; on this machine, stay on
    127.0.0.1 (Ray otherwise swaps a loopback node address for the host's routable one)."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if _loopback(address):
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")


def import_ray():
    try:
        import ray
    except ImportError:
        raise CampaignError("--ray needs the ray extra: pip install 'sil-quad[ray]' "
                            "(or pip install -e '.[ray]' in a checkout)") from None
    return ray


def ray_connect(address: str, jobs: int):
    ray_env(address)
    ray = import_ray()
    if ray.is_initialized():
        return ray, False
    kw = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        if address == "local":
            ray.init(num_cpus=jobs, object_store_memory=100 * 2 ** 20, **kw)
        else:
            ray.init(address=address, **kw)
    except Exception as e:  # ConnectionError, RuntimeError, ValueError from Ray
        raise CampaignError(f"cannot reach the Ray cluster at {address}: {str(e).splitlines()[0]}") from None
    return ray, True


def _ray_fly(c: Campaign, i: int) -> dict:
    return fly_run(c, i)


def _fingerprint_task() -> str:
    from sil_tools.lab.campaign.report import code_fingerprint
    return code_fingerprint()


def run_ray(c: Campaign, indices: list[int], address: str, jobs: int, on_row, stop=lambda: False,
            window: int | None = None) -> dict:
    """Fly ``indices`` on Ray; returns {"cpus": cluster CPUs}. Connects (and disconnects) unless
    the caller already initialised Ray."""
    ray, owned = ray_connect(address, jobs)
    try:
        from sil_tools.lab.campaign.report import code_fingerprint
        cpus = int(ray.cluster_resources().get("CPU", 1))
        remote_fp = ray.get(ray.remote(num_cpus=0)(_fingerprint_task).remote())
        if remote_fp != code_fingerprint():
            raise CampaignError("the Ray workers run other code than this driver (simulator/autopilot "
                                "sources differ): install the same version on every node")
        task = ray.remote(num_cpus=1, max_retries=MAX_ATTEMPTS, retry_exceptions=False)(_ray_fly)
        ref_c = ray.put(c)
        todo = list(reversed(indices))
        inflight = {}
        limit = window or max(2, 2 * cpus)
        try:
            while (todo or inflight) and not stop():
                while todo and len(inflight) < limit:
                    i = todo.pop()
                    inflight[task.remote(ref_c, i)] = i
                ready, _ = ray.wait(list(inflight), num_returns=1, timeout=0.5)
                for ref in ready:
                    i = inflight.pop(ref)
                    try:
                        row = ray.get(ref)
                    except Exception as e:  # WorkerCrashedError after the retries, node lost...
                        row = _died(c, i, MAX_ATTEMPTS + 1, f"ray: {type(e).__name__}")
                    on_row(row)
        finally:
            for ref in inflight:
                try:
                    ray.cancel(ref, force=True)
                except Exception:
                    pass
        return {"cpus": cpus}
    finally:
        if owned:
            ray.shutdown()
