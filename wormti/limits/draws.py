"""The friction draws of a reach (engineering.md §14): the case once, at each of a list of frictions, or drawn by
Monte-Carlo (the sweep's `[monte_carlo]` syntax and sampler, so one seed gives the same draws in both)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..model.case import Case
from .depth import with_friction

DRAW_KINDS = ("one", "list", "monte_carlo")
"""How the draws were made: the case itself; a list of frictions (a row each); Monte-Carlo draws (statistics)."""

MU_FLOOR = 0.01
"""The least dynamic friction of a `friction_draws` draw: the normal distribution is truncated there."""


@dataclass(frozen=True)
class Draws:
    """The cases a reach searches, one per friction draw, and how they were made (`DRAW_KINDS`)."""

    cases: tuple[Case, ...]
    kind: str = "one"

    def __post_init__(self) -> None:
        if self.kind not in DRAW_KINDS:
            raise ValueError(f"draw kind {self.kind!r} is not one of {DRAW_KINDS}")


def friction_draws(case: Case, n: int, mean: float, std: float, seed: int = 0, sampling: str = "random") -> list[Case]:
    """`n` copies of `case` with mu_d ~ normal(mean, std) truncated at >= MU_FLOOR (the sweep's Monte-Carlo, same
    seed -> same draws) and mu_s keeping the case's mu_s / mu_d."""
    from ..studies.sweepfile import Distribution, MonteCarlo

    if n < 1 or not (std > 0) or not (mean > 0):
        raise InputError(f"--friction-mc {n}:{mean:g}:{std:g}: give N >= 1, mean > 0 and std > 0")
    mc = MonteCarlo(n=n, seed=seed, sampling=sampling, params=(
        ("friction.dynamic", Distribution("normal", {"mean": mean, "std": std, "low": MU_FLOOR})),))
    return monte_carlo_cases(case, mc)


def monte_carlo_cases(case: Case, mc) -> list[Case]:
    """The cases of a sweep's `[monte_carlo]` block (`studies.sweepfile.MonteCarlo`) over friction.dynamic and/or
    friction.static (a dynamic draw alone keeps the case's mu_s / mu_d)."""
    from ..studies.sweepfile import monte_carlo_samples

    keys = [k for k, _ in mc.params]
    for k in keys:
        if k not in ("friction.dynamic", "friction.static"):
            raise InputError(f"monte_carlo.params.{k!r}: the reach draws friction only (friction.dynamic, "
                             "friction.static)")
    out = []
    for row in monte_carlo_samples(mc):
        v = dict(zip(keys, (float(a) for a in row)))
        dyn = v.get("friction.dynamic", case.friction.dynamic)
        stat = v.get("friction.static")
        if stat is not None and dyn > stat:
            dyn = stat
        out.append(with_friction(case, dyn, stat))
    return out


def read_monte_carlo(path: str | Path):
    """The `[monte_carlo]` table of a TOML file (a sweep file, say), parsed as `wormti sweep` does
    (`studies.sweepfile.MonteCarlo`)."""
    from ..model.casefile import read_toml_text
    from ..studies.sweepfile import parse_monte_carlo

    _, raw = read_toml_text(Path(path), "Monte-Carlo file")
    if "monte_carlo" not in raw:
        raise InputError(f"--monte-carlo {str(path)!r}: no [monte_carlo] table in the file")
    return parse_monte_carlo(raw["monte_carlo"])


def draws_of(case: Case, frictions: Sequence[float] = (), friction_mc: tuple[int, float, float] | None = None,
             monte_carlo_file: str | Path | None = None, seed: int = 0) -> Draws:
    """The draws asked for: at each of `frictions` (mu_d; mu_s keeping the case's ratio), `friction_mc` (N, mean,
    std) draws of mu_d with `seed`, the `[monte_carlo]` table of `monte_carlo_file`, or (none given) the case."""
    if sum(map(bool, (friction_mc, monte_carlo_file, frictions))) > 1:
        raise InputError("give one of --friction-mc, --monte-carlo and --friction")
    if frictions:
        return Draws(tuple(with_friction(case, mu) for mu in frictions), "list")
    if friction_mc:
        cases = friction_draws(case, *friction_mc, seed=seed)
    elif monte_carlo_file:
        cases = monte_carlo_cases(case, read_monte_carlo(monte_carlo_file))
    else:
        cases = [case]
    return Draws(tuple(cases), "monte_carlo" if len(cases) > 1 else "one")
