"""`wormti td`: torque-and-drag hook loads against bit depth, and `wormti td calibrate` against measured ones."""

from __future__ import annotations

import math
from pathlib import Path

import click

from wormti.numerics.loadcases import MODES, limit_flags

from .common import (
    Column,
    case_options,
    fail,
    handles_errors,
    json_option,
    output_lines,
    progress_bar,
    show,
    table_lines,
    units_option,
)

DEFAULT_ACTION = "loads"


def _friction(row: dict) -> str:
    return "case" if row["friction"] is None else f"{row['friction']:g}"


def _flags(row: dict) -> str:
    return ",".join(limit_flags(row)) or "ok"


LOAD_COLUMNS = (Column("mode", "mode", width=11, align="<"), Column("friction", get=_friction, width=8, gap=1),
                Column("bit depth", "bit_depth_m", ".1f", 13, unit="m"),
                Column("hook load", "hook_load_n", ".1f", 14, unit="N"),
                Column("torque", get=lambda r: math.nan if r["surface_torque_n_m"] is None else r["surface_torque_n_m"],
                       fmt=".2f", width=14, unit="N m"),
                Column("sinusoidal", "sinusoidal_length_m", ".1f", 15, unit="m"),
                Column("helical", "helical_length_m", ".1f", 12, unit="m"),
                Column("F/F_h max", "max_compression_ratio", ".3f", 9),
                Column("vm util", get=lambda r: math.nan if r["max_von_mises_ratio"] is None
                       else r["max_von_mises_ratio"], fmt=".3f", width=7),
                Column("limits", get=lambda r: _flags(r), align="<"))
"""The table of `wormti td`: one row per (mode, friction factor, bit depth)."""
ONSET_COLUMNS = (Column("friction", get=_friction, width=8), Column("bit depth", "bit_depth_m", ".1f", 13, unit="m"),
                 Column("hook load", "hook_load_n", ".1f", 14, unit="N"), Column("WOB", "wob_n", ".1f", 10, unit="N"))
"""The surface weight to helical buckling, one row per (friction factor, bit depth)."""
POINT_COLUMNS = (Column("mode", "mode", width=10, align="<"),
                 Column("bit depth", "bit_depth_m", ".1f", 13, unit="m", gap=1),
                 Column("measured", "measured_n", ".1f", 13, unit="N"),
                 Column("model", "modelled_n", ".1f", 10, unit="N"),
                 Column("residual", "residual_n", ".2f", 13, unit="N"))
"""The measured points of `wormti td calibrate` with the model's hook load and the residual."""
TORQUE_POINT_COLUMNS = (Column("mode", "mode", width=10, align="<"),
                        Column("bit depth", "bit_depth_m", ".1f", 13, unit="m", gap=1),
                        Column("torque", "measured_torque_n_m", ".1f", 14, unit="N m"),
                        Column("model", "modelled_torque_n_m", ".1f", 10, unit="N m"),
                        Column("residual", "torque_residual_n_m", ".2f", 13, unit="N m"))
"""The measured torques of `wormti td calibrate` with the model's surface torque and the residual."""


class TdGroup(click.Group):
    """`wormti td CASE ...` runs the default action (`loads`); `wormti td calibrate ...` the calibration."""

    def parse_args(self, ctx, args):
        if args and args[0] in ("-h", "--help"):
            return super().parse_args(ctx, args)
        if not args or args[0] not in self.commands:
            args = [DEFAULT_ACTION, *args]
        return super().parse_args(ctx, args)


@click.group(cls=TdGroup, context_settings={"help_option_names": ["-h", "--help"]})
def td() -> None:
    """Torque and drag (engineering.md §13, §17): pick-up, slack-off, sliding, rotating, drilling, reaming and
    backreaming hook loads and surface torques on the same grid and contact force as the dynamics.

    \b
    wormti td [CASE.toml] [--mode ...] [--friction MU ...] [--depths START:STOP:STEP] [-o TD.h5] [--plot FIG.png]
    wormti td calibrate CASE.toml MEASURED.csv [--per-hole-kind] [-o calibrated.toml] [--plot FIG.png]
    """


def _figure(store, path: Path, units: str = "si", quantity: str = "hook-load") -> None:
    from wormti.viz.broomstick import broomstick_plot
    from wormti.viz.canvas import save_figure

    fig, _ = broomstick_plot(store, units=units, quantity=quantity)
    save_figure(fig, path)


def _check_outputs(output, plot) -> None:
    from wormti.io.files import check_writable
    from wormti.viz.canvas import FIG_SUFFIXES

    if output is not None:
        check_writable(output)
    if plot is not None:
        if Path(plot).suffix.lower() not in FIG_SUFFIXES:
            fail(f"--plot {plot!r}: the figure must end in {', '.join(FIG_SUFFIXES)}")
        check_writable(plot)


@td.command(DEFAULT_ACTION)
@click.argument("case_file", required=False, type=click.Path(dir_okay=False))
@case_options
@click.option("--mode", "modes", multiple=True, type=click.Choice(MODES),
              help="Load case (repeatable; default pickup, slackoff, rotating). sliding: slack-off on bottom with "
                   "drilling.initial_wob_n; drilling: the same turning, with drilling.torque_on_bit_n_m; reaming / "
                   "backreaming: running in / pulling out while turning.")
@click.option("--rpm", default=None, metavar="RPM", help="String rotation in rev/min (overrides drilling.rpm).")
@click.option("--trip-speed", default=None, metavar="M/S",
              help="Tripping and reaming speed in m/s or with its unit, e.g. \"1 ft/s\" (overrides "
                   "drilling.trip_speed_m_s).")
@click.option("--friction", "frictions", multiple=True, type=click.FloatRange(min=0), metavar="MU",
              help="Friction factor for every hole section (repeatable; default: the case's, each section's "
                   "dynamic coefficient).")
@click.option("--depths", default=None, metavar="START:STOP:STEP",
              help="Bit depths in m (default: TD only); the string is tripped to each by shortening its top section.")
@click.option("--measured", type=click.Path(dir_okay=False), default=None,
              help="Measured hook loads (CSV: md_m|md_ft, hook_load_n|hook_load_kn|hook_load_klbf, mode) to "
                   "store and overlay.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Store (HDF5) with the tension, torque and contact-force profile of every row.")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Draw the broomstick (hook load against bit depth; beside it the surface torque when a mode "
                   "turns) to this figure (.png, .svg, .pdf).")
@click.option("--helical-onset/--no-helical-onset", "onset", default=None,
              help="Also find, per bit depth and friction factor, the hook load at which slacking off on bottom "
                   "first buckles the string helically (the broomstick's 'surface weight to helical buckling' "
                   "line). Default: on with --plot and --depths.")
@units_option
@json_option
@handles_errors
def loads(case_file, sets, modes, rpm, trip_speed, frictions, depths, measured, output, plot, onset, unit_system,
          as_json):
    """Hook loads and surface torques of CASE_FILE (default: the built-in case) by load case, friction factor
    and bit depth.

    The hook load is the top tension plus drilling.block_weight_n (positive = tension); the torque is the top
    drive's (0 in the modes without rotation). `wormti td calibrate` fits the friction factor to measured hook
    loads.
    """
    from wormti.analysis.tnd import hook_loads
    from wormti.io.measured import read_measured_csv
    from wormti.model.casefile import load_case
    from wormti.numerics.loadcases import parse_depths

    sets = [*sets, *(f"drilling.{k}={v}" for k, v in (("rpm", rpm), ("trip_speed_m_s", trip_speed)) if v is not None)]
    case, res = load_case(case_file, sets)
    bit_depths = parse_depths(depths) if depths is not None else None
    meas = read_measured_csv(measured) if measured is not None else None
    _check_outputs(output, plot)
    if onset is None:
        onset = plot is not None and bit_depths is not None
    with progress_bar(len(bit_depths or [0]), "td", enabled=not as_json and bit_depths is not None,
                      unit="depth") as update:
        r = hook_loads(case, res, modes, frictions, bit_depths, meas, onset, output, lambda k, n: update(k, n))
    if plot is not None:
        _figure(r.store, Path(plot), unit_system, "both")
    show(as_json, lambda: r.to_json(output, plot), lambda: [
        r.headline(unit_system), *table_lines(LOAD_COLUMNS, r.table.rows(), unit_system),
        *(_onset_lines(r, unit_system) if onset else []), *output_lines(store=output, figure=plot)])


def _onset_lines(r, unit_system: str) -> list:
    return [("helical", "surface weight to helical buckling (sliding on bottom, WOB raised until F = F_h "
                        "somewhere):"), *table_lines(ONSET_COLUMNS, r.table.onset_rows(), unit_system)]


@td.command()
@click.argument("case_file", type=click.Path(dir_okay=False))
@click.argument("measured_csv", type=click.Path(dir_okay=False))
@case_options
@click.option("--per-hole-kind", is_flag=True, help="Fit cased and open hole apart (needs [[well.hole]] with both).")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Write the calibrated case here (TOML): the slack-off (else sliding, pick-up) friction factor as "
                   "the dynamic coefficient, the one fitted to torques as friction.rotating.")
@click.option("--store", type=click.Path(dir_okay=False), default=None,
              help="Also write the fitted lines, measured points and residuals as a torque-and-drag store (HDF5).")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Draw the broomstick with the fitted lines and the measured points (.png, .svg, .pdf).")
@units_option
@json_option
@handles_errors
def calibrate(case_file, measured_csv, sets, per_hole_kind, output, store, plot, unit_system, as_json):
    """Fit the friction factor per load case of CASE_FILE to the hook loads of MEASURED_CSV (least squares),
    with the residual of every point and the RMS error; and, where MEASURED_CSV has a surface-torque column
    (surface_torque_n_m|_knm|_kft_lbf, optional rpm), the rotating friction factor to its torques
    (written as friction.rotating)."""
    from wormti.analysis.tnd import calibrate_case
    from wormti.io.files import check_writable
    from wormti.io.measured import read_measured_csv
    from wormti.model.casefile import load_case

    case, res = load_case(case_file, list(sets))
    meas = read_measured_csv(measured_csv)
    if output is not None:
        if Path(output).suffix.lower() != ".toml":
            fail(f"-o {output!r}: the calibrated case is a TOML file; give a name ending in .toml")
        check_writable(output)
    _check_outputs(store, plot)
    r = calibrate_case(case, res, meas, per_hole_kind, output, store, plot is not None, measured_csv)
    if plot is not None:
        _figure(r.store, Path(plot), unit_system)
    show(as_json, lambda: r.to_json(store, plot), lambda: [
        *r.summary(unit_system), *table_lines(POINT_COLUMNS, r.points(), unit_system),
        *(table_lines(TORQUE_POINT_COLUMNS, tp, unit_system) if (tp := r.torque_points()) else []),
        *r.written(),
        *output_lines(store=store, figure=plot)])
