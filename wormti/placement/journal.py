"""The journal of an optimisation's engine calls (JSON lines, fsynced), replayed when it is rerun.

The engine is deterministic and batch-invariant, so a rerun that asks for exactly the points of a
journalled call gets that call's outputs back without running; from the first call that differs the
journal is cut and the run goes on live.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np


def journal_path(record_path: str | Path) -> Path:
    """Where `optimise_and_record` journals the engine calls of the record at `record_path`."""
    p = Path(record_path)
    return p.with_name(p.name + ".journal")


class Journal:
    """The engine calls of an optimisation, one JSON line each (points and their outputs), appended as
    they finish, so an interrupted run replays them instead of simulating them again.

    The engine is deterministic and batch-invariant, so the same points of the same case on the same
    arch give the same outputs: a call is replayed when its points equal the journal's, bit for bit
    (JSON floats round-trip exactly). From the first call that differs, the journal is cut and the run
    goes on live. `key` names what the outputs depend on (resolved case, arch, engine, version); a
    journal with another key, or a torn last line, is not replayed.
    """

    def __init__(self, path: str | Path, key: str):
        self.path, self.key = Path(path), key
        self.calls: list[dict[str, Any]] = []
        if self.path.exists():
            try:
                lines = self.path.read_text().splitlines()
                head = json.loads(lines[0]) if lines else {}
            except (OSError, UnicodeDecodeError, json.JSONDecodeError):
                head = {}
            if isinstance(head, dict) and head.get("key") == key:
                for line in lines[1:]:
                    try:
                        self.calls.append(json.loads(line))
                    except json.JSONDecodeError:  # a line torn by the interruption: stop there
                        break
        self._rewrite()

    def _rewrite(self) -> None:
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        tmp.write_text("".join(json.dumps(r) + "\n" for r in [{"key": self.key}, *self.calls]))
        os.replace(tmp, self.path)

    def replay(self, call: int, X: np.ndarray) -> dict[str, Any] | None:
        """The journalled outputs of call number `call` if it evaluated exactly `X`, else None (and the
        journal is cut there)."""
        if call >= len(self.calls):
            return None
        rec = self.calls[call]
        if np.array_equal(np.asarray(rec["x"], dtype=float).reshape(X.shape), X):
            return rec
        self.calls = self.calls[:call]
        self._rewrite()
        return None

    def append(self, rec: dict[str, Any]) -> None:
        self.calls.append(rec)
        with open(self.path, "a") as fh:
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)
