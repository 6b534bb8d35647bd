"""The campaign store: every evaluation of a calibration, written before it is used.

One SQLite file in WAL mode with synchronous=FULL: a row is on disk once `put` returns, so a
run killed at any moment (kill -9 included) loses at most the evaluations still running.
Two tables:

- `campaign`: the settings that define the campaign (data, calibrator, budgets, seed, batch
  size) as one JSON text, so that a resumed run can tell whether it is the same campaign;
- `evaluations`: one row per evaluation, keyed by a hash of everything that defines it
  (stage, environment, its settings, parameters, seed): parameters, seed, fidelity,
  observable and status, the engine's diagnostics, wall time, zbgym version, time written.
"""
from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path

SCHEMA = """
CREATE TABLE IF NOT EXISTS campaign (id INTEGER PRIMARY KEY CHECK (id = 1), spec TEXT NOT NULL,
                                     created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS evaluations (
    key TEXT PRIMARY KEY, stage TEXT NOT NULL, env TEXT NOT NULL, fidelity TEXT, seed INTEGER NOT NULL,
    parameters TEXT NOT NULL, value REAL, status TEXT NOT NULL, error TEXT NOT NULL, attempt INTEGER NOT NULL,
    info TEXT NOT NULL, seconds REAL NOT NULL, version TEXT NOT NULL, written REAL NOT NULL);
"""
COLUMNS = ("key", "stage", "env", "fidelity", "seed", "parameters", "value", "status", "error", "attempt",
           "info", "seconds", "version", "written")


class StoreMismatch(ValueError):
    """The folder holds a campaign with other settings."""


class CampaignStore:
    def __init__(self, path):
        self.path = Path(path)
        self.db = sqlite3.connect(self.path, isolation_level=None)  # autocommit: each put is its own commit
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=FULL")
        self.db.executescript(SCHEMA)

    # -- the campaign's settings --------------------------------------------------------------
    def spec(self) -> dict | None:
        row = self.db.execute("SELECT spec FROM campaign WHERE id = 1").fetchone()
        return None if row is None else json.loads(row[0])

    def claim(self, spec: dict, resume: bool) -> bool:
        """Bind the store to `spec`. Returns True when it already held evaluations of this
        campaign. A different campaign, or a stored one without `resume`, is a StoreMismatch."""
        held = self.spec()
        if held is None:
            self.db.execute("INSERT INTO campaign VALUES (1, ?, ?)", (json.dumps(spec, sort_keys=True), time.time()))
            return False
        if held != json.loads(json.dumps(spec, sort_keys=True)):
            differ = sorted(k for k in set(held) | set(spec) if held.get(k) != spec.get(k))
            raise StoreMismatch(f"{self.path.parent} holds a different campaign (settings that differ: "
                                f"{', '.join(differ)}); use another --out folder")
        if not resume:
            raise StoreMismatch(f"{self.path.parent} already holds this campaign; add --resume to continue it "
                                "or use another --out folder")
        return True

    # -- evaluations --------------------------------------------------------------------------
    def get(self, key: str) -> dict | None:
        row = self.db.execute(f"SELECT {', '.join(COLUMNS)} FROM evaluations WHERE key = ?", (key,)).fetchone()
        return None if row is None else self._row(row)

    def put(self, row: dict) -> None:
        values = {**row, "parameters": json.dumps(row["parameters"], sort_keys=True),
                  "info": json.dumps(row["info"], sort_keys=True, default=_jsonable), "written": time.time()}
        self.db.execute(f"INSERT OR REPLACE INTO evaluations ({', '.join(COLUMNS)}) VALUES "
                        f"({', '.join('?' * len(COLUMNS))})", [values[c] for c in COLUMNS])

    def rows(self, stage: str | None = None) -> list[dict]:
        sql = f"SELECT {', '.join(COLUMNS)} FROM evaluations"
        args = ()
        if stage is not None:
            sql += " WHERE stage = ?"
            args = (stage,)
        return [self._row(r) for r in self.db.execute(sql + " ORDER BY written", args)]

    def elapsed(self) -> float:
        """Seconds from the campaign's creation to its last stored evaluation (over every run
        of it, resumed or not): what the whole campaign cost, however often it was stopped."""
        row = self.db.execute("SELECT c.created, MAX(e.written) FROM campaign c, evaluations e").fetchone()
        return 0.0 if row is None or row[1] is None else float(row[1] - row[0])

    def count(self) -> int:
        return int(self.db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0])

    @staticmethod
    def _row(values) -> dict:
        row = dict(zip(COLUMNS, values))
        row["parameters"] = json.loads(row["parameters"])
        row["info"] = json.loads(row["info"])
        return row

    def close(self):
        self.db.close()


def _jsonable(x):
    if hasattr(x, "tolist"):
        return x.tolist()
    return str(x)
