"""Shared fixtures. Taichi is initialised once per test session (kernels compile once). Helpers the test modules
share are plain modules beside this file: tests/helpers.py (short cases, the engine-against-reference tolerance) and
tests/engine_cases.py (the engine tests' batches)."""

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
