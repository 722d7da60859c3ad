"""The plot kinds by name (what `wormti plot KIND FILE` draws): which file each reads, the checks that say
which kind a file wants, and the drawing. Every kind returns (Figure, data), `data` in SI units."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from .. import analysis as an
from ..io.results import OPT_FORMAT, file_format, open_optimization
from ..io.tdstore import is_td, open_td
from .broomstick import QUANTITIES as BROOMSTICK_QUANTITIES
from .broomstick import broomstick_plot
from .canvas import PlotError
from .optimization import optimization_plot
from .profile import PROFILE, profile_plot
from .sweep import sweep_plot
from .well import well_plot
from .wob import wob_plot

KINDS = ("wob", "profile", "sweep", "optimization", "well", "broomstick")
QUANTITIES = {"profile": tuple(PROFILE), "broomstick": BROOMSTICK_QUANTITIES}
"""The quantities a kind draws (`--quantity`), its default first."""
RESULTS_KINDS = ("wob", "profile", "sweep", "well")
"""The kinds drawn from a results file or sweep store (wob, profile and well also from an optimisation
record's runs)."""


@dataclass(frozen=True)
class PlotOptions:
    """The options of the kinds that take some (profile, broomstick: quantity (None: the kind's first in
    QUANTITIES); profile: window; sweep: x, y, hue, heatmap)."""

    quantity: str | None = None
    window: bool = True
    x: str | None = None
    y: str = "wob_mean_n"
    hue: str | None = None
    heatmap: bool = False


def check_source(kind: str, path: str | Path, selects: Sequence[str] = ()) -> None:
    """PlotError (with the kind to try) when `path` is not the file `kind` draws, or `selects` do not apply;
    ResultsError when it is not a wormti file. Reads only the file's format, not its data."""
    if kind not in KINDS:
        raise PlotError(f"unknown plot kind {kind!r}; choose one of {', '.join(KINDS)}")
    if is_td(path) and kind != "broomstick":
        raise PlotError(f"{str(path)!r} is a torque-and-drag store; try `wormti plot broomstick`")
    if kind == "broomstick":
        if selects:
            raise PlotError("--select does not apply to broomstick plots")
        return
    fmt = file_format(path)
    if kind == "optimization":
        if fmt != OPT_FORMAT:
            raise PlotError(f"{str(path)!r} is a results/sweep file, not an optimisation record; `wormti plot "
                            "optimization` needs the output of `wormti optimize` (try wob, profile, sweep or well)")
        if selects:
            raise PlotError("--select does not apply to optimization plots")
    elif kind == "sweep" and fmt == OPT_FORMAT:
        raise PlotError(f"{str(path)!r} is an optimisation record, not a sweep store; try `wormti plot optimization`")


def draw(kind: str, path: str | Path, selects: Sequence[str] = (), units: str = "si",
         options: PlotOptions = PlotOptions()):
    """(Figure, data) of plot `kind` from the file at `path` (checked by `check_source` first), the instances
    matching `selects` (KEY=VALUE, `analysis.select_instances`), axes in the unit system `units`."""
    check_source(kind, path, selects)
    quantity = options.quantity
    if kind in QUANTITIES:
        quantity = quantity or QUANTITIES[kind][0]
        if quantity not in QUANTITIES[kind]:
            raise PlotError(f"--quantity {quantity!r} does not apply to {kind} plots: choose one of "
                            f"{', '.join(QUANTITIES[kind])}")
    if kind == "broomstick":
        return broomstick_plot(open_td(path), units=units, quantity=quantity)
    if kind == "optimization":
        tables, attrs, runs = open_optimization(path)
        return optimization_plot(tables, attrs, runs, units=units)
    if file_format(path) == OPT_FORMAT:
        _, _, res = open_optimization(path)
        if res is None:
            raise PlotError(f"{str(path)!r} holds no WOB runs; try `wormti plot optimization`")
    else:
        res = an.open_store(path)
    inst = list(an.select_instances(res, list(selects))) if selects else None
    if kind == "wob":
        return wob_plot(res, inst, units=units)
    if kind == "profile":
        return profile_plot(res, inst, quantity, window=options.window, units=units)
    if kind == "well":
        return well_plot(res, inst, units=units)
    return sweep_plot(res, options.y, options.x, options.hue, options.heatmap, inst, units=units)

