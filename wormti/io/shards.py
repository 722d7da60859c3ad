"""A sweep store's shard folder while the sweep runs: one HDF5 shard per batch and an index.

    STUDY.h5.shards/batch-0000.h5 ...   each written whole under a temporary name, then renamed
    STUDY.h5.shards/index.json          the sweep's hash, its batch size and the finished batches

A shard that exists is complete; a shard of another sweep, or for other instances, is never used.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path
from typing import Any

import h5py

from .files import atomic_path, write_json_atomic
from .results import Results, missing_datasets, read_group, write_group

INDEX = "index.json"
TEMPORARY_GLOB = ".batch-*.tmp"
"""Shards half-written by a process killed mid-write (`files.atomic_path` names)."""


def shard_dir(store: str | Path) -> Path:
    store = Path(store)
    return store.with_name(store.name + ".shards")


def shard_path(sdir: Path, batch_id: int) -> Path:
    return sdir / f"batch-{batch_id:04d}.h5"


def write_shard(path: Path, res: Results, sweep_hash: str, batch_id: int, instances: list[int]) -> None:
    """The results of one batch, for the global `instances`, stamped with the sweep's hash and the host."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        write_group(f, res, {**res.attrs, "sweep_hash": sweep_hash, "batch_id": batch_id,
                             "instances": json.dumps(instances), "host": socket.gethostname()})


def shard_ok(path: Path, sweep_hash: str, instances: list[int]) -> bool:
    """A finished shard of this sweep for exactly these instances, with every dataset (anything else is
    rerun: shards are renamed into place complete, so only later damage makes one fail here)."""
    try:
        with h5py.File(path, "r") as f:
            return (f.attrs.get("sweep_hash") == sweep_hash and json.loads(f.attrs["instances"]) == instances
                    and not missing_datasets(f))
    except (OSError, KeyError, ValueError):
        return False


def read_shard(path: Path) -> Results:
    with h5py.File(path, "r") as f:
        return read_group(f)


def shard_hashes(sdir: Path) -> set[str]:
    """The sweep hashes of the readable shards in `sdir` (unreadable ones are rerun anyway)."""
    out = set()
    for path in sdir.glob("batch-*.h5"):
        try:
            with h5py.File(path, "r") as f:
                out.add(str(f.attrs.get("sweep_hash", "")))
        except OSError:
            pass
    return out


def read_index(sdir: Path) -> dict[str, Any] | None:
    """The shard folder's index ({"sweep_hash", "batch_size", "batches", "done"}); None when absent or
    unreadable (the shards carry the hash too)."""
    try:
        info = json.loads((sdir / INDEX).read_text())
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) else None


def write_index(sdir: Path, sweep_hash: str, batch_size: int, n_batches: int, done: list[int]) -> None:
    write_json_atomic(sdir / INDEX, {"sweep_hash": sweep_hash, "batch_size": batch_size, "batches": n_batches,
                                     "done": sorted(done)})


def remove_temporaries(sdir: Path) -> None:
    for tmp in sdir.glob(TEMPORARY_GLOB):
        tmp.unlink(missing_ok=True)


__all__ = ["INDEX", "read_index", "read_shard", "remove_temporaries", "shard_dir", "shard_hashes", "shard_ok",
           "shard_path", "write_index", "write_shard"]
