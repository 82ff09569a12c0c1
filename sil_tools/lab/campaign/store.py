"""A campaign's output directory: the file as run, one CSV row per flight, the summary.

- ``campaign.toml``: the campaign file's text as run. A later run into the same directory
  must bring the same text (sha256), else it refuses: the rows belong to another campaign.
- ``runs.csv``: one row per flight, appended, flushed and fsynced when the flight ends, so a
  killed campaign loses only the flights in the air. Floats are ``repr`` (they read back
  exactly). A torn last line (killed mid-write) is cut on the next open. Resume reads the
  indices stored and flies the rest; a row with an ``error`` is flown again (the newest row
  of an index counts).
- ``.lock``: one campaign process per directory at a time.
"""

from __future__ import annotations

import csv
import fcntl
import io
import os
from pathlib import Path

from sil_tools.lab.campaign.runs import columns, decode, encode
from sil_tools.lab.campaign.spec import Campaign, CampaignError


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class Store:
    def __init__(self, out: Path, c: Campaign, create: bool = True):
        self.out = Path(out)
        self.c = c
        self.cols = columns(c)
        self.csv = self.out / "runs.csv"
        if create:
            self.out.mkdir(parents=True, exist_ok=True)
        elif not self.out.is_dir():
            raise CampaignError(f"no campaign output in {str(self.out)!r}")
        self._lock = None
        if create:
            self._lock = open(self.out / ".lock", "w")
            try:
                fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                raise CampaignError(f"{self.out} is in use by another campaign process") from None
        copy = self.out / "campaign.toml"
        if copy.exists():
            if copy.read_text(encoding="utf-8") != c.source:
                raise CampaignError(f"{self.out} holds runs of another campaign file (campaign.toml "
                                    "differs); use another --out")
        elif create:
            tmp = copy.with_suffix(".tmp")
            tmp.write_text(c.source, encoding="utf-8")
            os.replace(tmp, copy)
            _fsync_dir(self.out)
        if create:
            self._repair()

    def _repair(self) -> None:
        """Cut a torn last line; check the header is this campaign's."""
        if not self.csv.exists() or self.csv.stat().st_size == 0:
            return
        with open(self.csv, "rb+") as fh:
            data = fh.read()
            end = data.rfind(b"\n") + 1
            if end < len(data):
                fh.truncate(end)
        head = data.split(b"\n", 1)[0].decode()
        if head.split(",") != self.cols:
            raise CampaignError(f"{self.csv} has other columns than this campaign's; use another --out")

    def rows(self) -> dict[int, dict]:
        """index -> newest stored row (text values, as in the file)."""
        out = {}
        if not self.csv.exists():
            return out
        with open(self.csv, newline="", encoding="utf-8") as fh:
            for r in csv.DictReader(fh):
                if None in r or any(v is None for v in r.values()):
                    continue  # a short or long line: not a whole row
                try:
                    out[int(r["index"])] = r
                except ValueError:
                    continue
        return out

    def values(self) -> list[dict]:
        """Every stored row as values, by index."""
        return [decode(r) for _, r in sorted(self.rows().items())]

    def todo(self, runs: int) -> list[int]:
        have = self.rows()
        return [i for i in range(runs) if i not in have or have[i]["error"]]

    def append(self, row: dict) -> None:
        new = not self.csv.exists() or self.csv.stat().st_size == 0
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.cols, lineterminator="\n")
        if new:
            w.writeheader()
        w.writerow(encode(row, self.cols))
        with open(self.csv, "a", encoding="utf-8", newline="") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        if new:
            _fsync_dir(self.out)

    def close(self) -> None:
        if self._lock is not None:
            self._lock.close()
            self._lock = None
