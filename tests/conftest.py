"""Shared fixtures. Taichi is initialised once per test session (kernels compile once)."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    """Initialise the Taichi CPU backend once (two threads, float64)."""
    from wormti.engine import backend

    backend.init("cpu", 2)
    yield


def short_case(*sets: str, base: str | None = None):
    """The built-in default (or a case file) shortened for tests, with extra `--set` overrides."""
    from wormti.model.casefile import load_case

    case, _ = load_case(base, ["numerics.duration_s=2", "numerics.settle_s=0.5", *sets])
    return case
