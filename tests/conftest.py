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


PAPER_START = ('drilling.initial_state="static_limit"', "drilling.initial_wob_n=0")
"""The paper's start (engineering.md §11), which the tests of the paper's set-up were written for; the built-in
default case drills ahead in steady sliding with 20 kN WOB."""


def short_case(*sets: str, base: str | None = None):
    """The built-in default (or a case file) at the paper's start, shortened for tests, with extra `--set`
    overrides (which may switch the start back to sliding)."""
    from wormti.model.casefile import load_case

    case, _ = load_case(base, [*PAPER_START, "numerics.duration_s=2", "numerics.settle_s=0.5", *sets])
    return case
