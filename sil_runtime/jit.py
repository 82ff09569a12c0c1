"""The hot path's one switch: the same plain-float source, compiled by numba where it can be.

The arithmetic on the lockstep path (the plant's RK4 period, the state filter, the control
cascade, the mixer) is written once, in plain Python over floats and tuples, and marked
``@hot``. With numba importable (the default install), ``@hot`` compiles it with
``numba.njit``; without numba, or with ``SIL_JIT=0`` in the environment, it is the plain
function itself. Both paths give the same floats bit for bit (tests/test_hot_path.py):

- no ``fastmath`` (it reorders and fuses operations), ``error_model="python"``;
- no ``math.hypot`` in a hot function (CPython's differs from libm's in the last bit):
  :func:`sil_contract.frames.hypot2` instead;
- a hot function never relies on an exception (numba returns NaN where Python raises on a
  domain error): clamp before ``asin``/``sqrt``, as the laws do;
- plain tuples across the boundary (a NamedTuple such as ``State`` costs ~7 us to type
  per call: pass ``tuple(X)``), no dataclass or Enum inside, explicit signatures on the
  entry kernels called from Python (ints then become floats, as they would in arithmetic).

Compiled code is cached on disk (``cache=True``) in one directory per version of the hot
source: its name is a hash of every hot module's text, numba's and Python's versions. So an
edit to a module that another kernel calls can never leave stale machine code in use (numba
keys its cache on the calling file only), and a read-only install (site-packages, a docker
image) still caches. The directory is ``$SIL_JIT_CACHE``, else
``$XDG_CACHE_HOME/sil-quad/numba`` (``~/.cache/...``); where that is not writable, a
directory under the system temp dir; where nothing is, compiled code is not cached (every
start compiles: seconds). ``sil warm`` fills the cache (``make install`` and the docker
image run it), ``sil up`` runs it once before starting N vehicles on a cold cache.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from importlib import metadata
from pathlib import Path

_ROOT = Path(__file__).resolve().parent.parent
_HOT_DIRS = ("sil_runtime", "sil_contract", "simulator", "autopilot/control", "autopilot/estimation")  # where @hot may appear
#   (sil_runtime: this module, so a change to how @hot compiles recompiles too)
_MARK = "@hot"


def _wanted() -> tuple[bool, str]:
    if os.environ.get("SIL_JIT", "1").strip().lower() in ("0", "off", "no", "false"):
        return False, "SIL_JIT=0"
    if os.environ.get("NUMBA_DISABLE_JIT", "0").strip() not in ("", "0"):
        return False, "NUMBA_DISABLE_JIT set"
    return True, ""


def hot_files(root: Path = _ROOT) -> list[Path]:
    """Every module with hot (compiled) functions: what the cache key hashes."""
    out = []
    for d in _HOT_DIRS:
        for p in sorted((root / d).glob("*.py")):
            try:
                if _MARK in p.read_text(encoding="utf-8"):
                    out.append(p)
            except OSError:
                continue
    return out


def source_key(numba_version: str, root: Path = _ROOT) -> str:
    """The cache directory's name: a hash of every hot module's text and the versions."""
    h = hashlib.sha256()
    for p in hot_files(root):
        h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
    h.update(f"numba {numba_version} python {sys.version} {sys.platform}".encode())
    return h.hexdigest()[:16]


def _writable(d: Path) -> bool:
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe = d / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return True
    except OSError:
        return False


def _cache_dir(key: str) -> Path | None:
    base = os.environ.get("SIL_JIT_CACHE")
    if base:
        candidates = [Path(base)]
    else:
        xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        candidates = [Path(xdg) / "sil-quad" / "numba"]
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    candidates.append(Path(tempfile.gettempdir()) / f"sil-quad-numba-{uid}")
    for c in candidates:
        if _writable(c / key):
            return c / key
    return None


def _numba_version() -> str | None:
    """The installed numba's version, without importing it (``sil up`` stays light)."""
    if importlib.util.find_spec("numba") is None:
        return None
    try:
        return metadata.version("numba")
    except metadata.PackageNotFoundError:
        return None


ENABLED, REASON = _wanted()
VERSION: str | None = None
CACHE_DIR: Path | None = None
if ENABLED:
    VERSION = _numba_version()
    if VERSION is None:
        ENABLED, REASON = False, "numba not installed"
if ENABLED:
    CACHE_DIR = _cache_dir(source_key(VERSION))

_OPTIONS = dict(fastmath=False, error_model="python", nogil=True)
_numba = None  # the numba module, imported by the first @hot function


def _load_numba():
    """Import numba (once) and point its cache here; None if that fails (plain path)."""
    global _numba, ENABLED, REASON
    if _numba is None and ENABLED:
        try:
            import numba
        except Exception as e:  # a broken install: run plain rather than not at all
            ENABLED, REASON = False, f"numba failed to import: {e}"
            return None
        if CACHE_DIR is not None:
            numba.config.CACHE_DIR = str(CACHE_DIR)  # read when each function is decorated
        _numba = numba
    return _numba


def hot(signature=None):
    """Compile ``fn`` with numba (cached) when enabled; else return it unchanged.

    ``@hot`` for a kernel only other kernels call (typed lazily from the caller);
    ``@hot("UniTuple(float64, 12)(...)")`` for an entry kernel called from Python.
    """
    def deco(fn):
        numba = _load_numba()
        if numba is None:
            return fn
        opts = dict(_OPTIONS, cache=CACHE_DIR is not None)
        jit = numba.njit(signature, **opts) if signature is not None else numba.njit(**opts)
        return jit(fn)
    if callable(signature):  # bare @hot
        fn, signature = signature, None
        return deco(fn)
    return deco


def describe() -> dict:
    """What the hot path runs on, for the startup log and the benchmark's JSON."""
    if not ENABLED:
        return {"compiler": "plain Python", "reason": REASON, "cache_dir": None}
    return {"compiler": f"numba {VERSION}", "reason": "",
            "cache_dir": str(CACHE_DIR) if CACHE_DIR else None}


def summary() -> str:
    d = describe()
    if d["compiler"] == "plain Python":
        return f"hot path: plain Python ({d['reason']})"
    return f"hot path: {d['compiler']} (cache {d['cache_dir'] or 'off: no writable directory'})"


WARM_MARK = ".warm"


def is_warm() -> bool:
    """Every kernel of this source version is in the cache (or nothing is compiled)."""
    return not ENABLED or CACHE_DIR is None or (CACHE_DIR / WARM_MARK).exists()


def mark_warm() -> None:
    if ENABLED and CACHE_DIR is not None:
        try:
            (CACHE_DIR / WARM_MARK).write_text("")
        except OSError:
            pass
