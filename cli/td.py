"""`wormti td`: torque-and-drag hook loads against bit depth, and `wormti td calibrate` against measured ones."""

from __future__ import annotations

from pathlib import Path

import click

from wormti.units import display_unit

from .common import case_options, emit_json, fail, handles_errors, json_option, progress_bar, units_option

DEFAULT_ACTION = "loads"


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
    """Torque and drag (engineering.md §13): pick-up, slack-off, rotating and sliding hook loads on the same grid
    and contact force as the dynamics.

    \b
    wormti td [CASE.toml] [--mode ...] [--friction MU ...] [--depths START:STOP:STEP] [-o TD.h5] [--plot FIG.png]
    wormti td calibrate CASE.toml MEASURED.csv [--per-hole-kind] [-o calibrated.toml] [--plot FIG.png]
    """


def _figure(store, path: Path, units: str = "si") -> None:
    from wormti.viz.broomstick import broomstick_plot
    from wormti.viz.canvas import save_figure

    fig, _ = broomstick_plot(store, units=units)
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


def _attrs(case, res) -> dict:
    from wormti import __version__
    from wormti.model.casefile import case_hash, resolved_toml

    # no Taichi here: the load cases are NumPy marches
    return {"case_toml": resolved_toml(res), "case_hash": case_hash(res), "wormti_version": __version__,
            "case_name": case.name, "block_weight_n": case.drilling.block_weight_n,
            "normal_force_sign": case.friction.normal_force_sign}


@td.command(DEFAULT_ACTION)
@click.argument("case_file", required=False, type=click.Path(dir_okay=False))
@case_options
@click.option("--mode", "modes", multiple=True, type=click.Choice(["pickup", "slackoff", "rotating", "sliding"]),
              help="Load case (repeatable; default pickup, slackoff, rotating). sliding: slack-off on bottom with "
                   "drilling.initial_wob_n.")
@click.option("--friction", "frictions", multiple=True, type=click.FloatRange(min=0), metavar="MU",
              help="Friction factor for every hole section (repeatable; default: the case's, each section's "
                   "dynamic coefficient).")
@click.option("--depths", default=None, metavar="START:STOP:STEP",
              help="Bit depths in m (default: TD only); the string is tripped to each by shortening its top section.")
@click.option("--measured", type=click.Path(dir_okay=False), default=None,
              help="Measured hook loads (CSV: md_m|md_ft, hook_load_n|hook_load_kn|hook_load_klbf, mode) to "
                   "store and overlay.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Store (HDF5) with the tension and contact-force profile of every row.")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Draw the broomstick (hook load against bit depth) to this figure (.png, .svg, .pdf).")
@click.option("--helical-onset/--no-helical-onset", "onset", default=None,
              help="Also find, per bit depth and friction factor, the hook load at which slacking off on bottom "
                   "first buckles the string helically (the broomstick's 'surface weight to helical buckling' "
                   "line). Default: on with --plot and --depths.")
@units_option
@json_option
@handles_errors
def loads(case_file, sets, modes, frictions, depths, measured, output, plot, onset, unit_system, as_json):
    """Hook loads of CASE_FILE (default: the built-in case) by load case, friction factor and bit depth.

    The hook load is the top tension plus drilling.block_weight_n (positive = tension). `wormti td calibrate`
    fits the friction factor to measured hook loads.
    """
    from wormti.analysis.tnd import td_store
    from wormti.io.measured import read_measured_csv
    from wormti.io.tdstore import write_td
    from wormti.model.casefile import load_case
    from wormti.numerics.loadcases import DEFAULT_MODES, hook_load_table, parse_depths

    case, res = load_case(case_file, list(sets))
    modes = tuple(dict.fromkeys(modes)) or DEFAULT_MODES
    fr = tuple(dict.fromkeys(frictions)) or (None,)
    bit_depths = parse_depths(depths) if depths is not None else None
    meas = read_measured_csv(measured) if measured is not None else None
    _check_outputs(output, plot)
    with progress_bar(len(bit_depths or [0]), "td", enabled=not as_json and bit_depths is not None,
                      unit="depth") as update:
        if onset is None:
            onset = plot is not None and bit_depths is not None
        table = hook_load_table(case, modes, fr, bit_depths, progress=lambda k, n: update(k, n), onset=onset)
    store = td_store(table, _attrs(case, res), meas)
    if output is not None:
        write_td(output, store)
    if plot is not None:
        _figure(store, Path(plot), unit_system)
    if as_json:
        emit_json({"case": case.name, "block_weight_n": case.drilling.block_weight_n, "modes": list(modes),
                   "frictions": [f for f in fr], "bit_depths_m": sorted(set(table.bit_depth_m.tolist())),
                   "rows": table.rows(), "helical_onset": table.onset_rows() if onset else None,
                   "store": None if output is None else str(output),
                   "figure": None if plot is None else str(plot)})
        return
    (fu, ff), (lu, lf) = display_unit("N", unit_system), display_unit("m", unit_system)
    click.echo(f"case        {case.name}: hook load = top tension + block weight "
               f"{case.drilling.block_weight_n * ff:g} {fu} (positive = tension)")
    click.echo(f"   mode       friction   {'bit depth (' + lu + ')':>13}   {'hook load (' + fu + ')':>14}   "
               f"{'sinusoidal (' + lu + ')':>15}   {'helical (' + lu + ')':>12}   F/F_h max   yield")
    for r in table.rows():
        f = "case" if r["friction"] is None else f"{r['friction']:g}"
        click.echo(f"   {r['mode']:<10} {f:>8}   {r['bit_depth_m'] * lf:13.1f}   {r['hook_load_n'] * ff:14.1f}   "
                   f"{r['sinusoidal_length_m'] * lf:15.1f}   {r['helical_length_m'] * lf:12.1f}   "
                   f"{r['max_compression_ratio']:9.3f}   {'YIELD' if r['yielded'] else 'ok'}")
    if onset:
        click.echo("helical     surface weight to helical buckling (sliding on bottom, WOB raised until F = F_h "
                   "somewhere):")
        click.echo(f"   friction   {'bit depth (' + lu + ')':>13}   {'hook load (' + fu + ')':>14}   "
                   f"{'WOB (' + fu + ')':>10}")
        for r in table.onset_rows():
            f = "case" if r["friction"] is None else f"{r['friction']:g}"
            click.echo(f"   {f:>8}   {r['bit_depth_m'] * lf:13.1f}   {r['hook_load_n'] * ff:14.1f}   "
                       f"{r['wob_n'] * ff:10.1f}")
    if output is not None:
        click.echo(f"store       {output}")
    if plot is not None:
        click.echo(f"figure      {plot}")


@td.command()
@click.argument("case_file", type=click.Path(dir_okay=False))
@click.argument("measured_csv", type=click.Path(dir_okay=False))
@case_options
@click.option("--per-hole-kind", is_flag=True, help="Fit cased and open hole apart (needs [[well.hole]] with both).")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Write the calibrated case here (TOML): the slack-off (else sliding, pick-up) friction factor as "
                   "the dynamic coefficient.")
@click.option("--store", type=click.Path(dir_okay=False), default=None,
              help="Also write the fitted lines, measured points and residuals as a torque-and-drag store (HDF5).")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Draw the broomstick with the fitted lines and the measured points (.png, .svg, .pdf).")
@units_option
@json_option
@handles_errors
def calibrate(case_file, measured_csv, sets, per_hole_kind, output, store, plot, unit_system, as_json):
    """Fit the friction factor per load case of CASE_FILE to the hook loads of MEASURED_CSV (least squares),
    with the residual of every point and the RMS error."""
    import numpy as np

    from wormti.analysis.tnd import calibrate as fit_friction
    from wormti.analysis.tnd import calibrated_raw, td_store
    from wormti.io.files import atomic_path, check_writable
    from wormti.io.measured import read_measured_csv
    from wormti.io.tdstore import write_td
    from wormti.model.casefile import build_case, load_case, resolve, resolved_toml
    from wormti.numerics.loadcases import hook_load_table

    case, res = load_case(case_file, list(sets))
    meas = read_measured_csv(measured_csv)
    if output is not None:
        if Path(output).suffix.lower() != ".toml":
            fail(f"-o {output!r}: the calibrated case is a TOML file; give a name ending in .toml")
        check_writable(output)
    _check_outputs(store, plot)
    cal = fit_friction(case, meas, per_hole_kind)
    mode_used = None
    if output is not None:
        raw, mode_used = calibrated_raw(res, cal)
        build_case(resolve(raw))  # valid before it is written
        with atomic_path(output) as tmp:
            tmp.write_text(f"# calibrated by `wormti td calibrate` from {measured_csv}: the {mode_used} friction "
                           "factor as the dynamic coefficient\n" + resolved_toml(raw))
    if store is not None or plot is not None:
        depths = np.unique(np.r_[meas.md_m, case.length_m])
        depths = depths[depths >= case.numerics.node_spacing_m]
        tables, labels = [], []
        for mode, fit in cal.friction.items():
            if fit is None:
                t = hook_load_table(case, (mode,), (None,), depths)
                lab = "model"
            elif not per_hole_kind:
                t = hook_load_table(case, (mode,), (fit["all"],), depths)
                lab = f"fitted mu = {fit['all']:.3f}"
            else:
                c2 = build_case(resolve(calibrated_raw(res, _only(cal, mode))[0]))
                t = hook_load_table(c2, (mode,), (None,), depths)
                lab = f"fitted cased {fit['cased']:.3f}, open {fit['open']:.3f}"
            tables.append(t)
            labels += [lab] * len(t.mode)
        st = td_store(_concat(tables), _attrs(case, res), meas, labels, cal.residual_n)
        if store is not None:
            write_td(store, st)
        if plot is not None:
            _figure(st, Path(plot), unit_system)
    points = [{"mode": m, "bit_depth_m": float(d), "measured_n": float(h), "modelled_n": float(x),
               "residual_n": float(r)}
              for m, d, h, x, r in zip(meas.mode, meas.md_m, meas.hook_load_n, cal.modelled_n, cal.residual_n)]
    if as_json:
        emit_json({"case": case.name, "per_hole_kind": per_hole_kind, "friction": cal.friction,
                   "std_error": cal.std_error, "rms_n": cal.rms_n, "rms_total_n": cal.rms_total_n,
                   "points": points, "calibrated_case": None if output is None else str(output),
                   "written_mode": mode_used, "store": store, "figure": plot})
        return
    (fu, ff), (lu, lf) = display_unit("N", unit_system), display_unit("m", unit_system)
    click.echo(f"case        {case.name}: {len(points)} measured points from {measured_csv}")
    for mode, fit in cal.friction.items():
        n = cal.points[mode]
        if fit is None:
            click.echo(f"{mode:<11} no axial friction off bottom; RMS {cal.rms_n[mode] * ff:.2f} {fu} over {n} points")
            continue
        se = cal.std_error[mode]
        vals = ", ".join(f"{k} {v:.4f} +- {se[k]:.4f}" for k, v in fit.items())
        click.echo(f"{mode:<11} friction {vals}; RMS {cal.rms_n[mode] * ff:.2f} {fu} over {n} points")
    click.echo(f"RMS error   {cal.rms_total_n * ff:.2f} {fu} (all points)")
    click.echo(f"   mode       {'bit depth (' + lu + ')':>13}   {'measured (' + fu + ')':>13}   "
               f"{'model (' + fu + ')':>10}   {'residual (' + fu + ')':>13}")
    for p in points:
        click.echo(f"   {p['mode']:<10} {p['bit_depth_m'] * lf:13.1f}   {p['measured_n'] * ff:13.1f}   "
                   f"{p['modelled_n'] * ff:10.1f}   {p['residual_n'] * ff:13.2f}")
    if output is not None:
        click.echo(f"calibrated  {output}  ({mode_used} friction as the dynamic coefficient)")
    if store is not None:
        click.echo(f"store       {store}")
    if plot is not None:
        click.echo(f"figure      {plot}")


def _only(cal, mode):
    """`cal` with only `mode`'s fit (so `calibrated_raw` writes that mode's friction)."""
    import dataclasses

    return dataclasses.replace(cal, friction={mode: cal.friction[mode]})


def _concat(tables):
    import numpy as np

    from wormti.numerics.loadcases import HookLoadTable

    width = max(t.md_m.shape[1] for t in tables)

    def pad(a):
        out = np.full((a.shape[0], width), np.nan)
        out[:, :a.shape[1]] = a
        return out

    def cat(get, fill=np.nan):
        parts = [get(t) for t in tables]
        if any(p is None for p in parts):
            return None
        out = np.full((sum(p.shape[0] for p in parts), width), fill, dtype=parts[0].dtype)
        k = 0
        for p in parts:
            out[k:k + p.shape[0], :p.shape[1]] = p
            k += p.shape[0]
        return out

    keys = set.intersection(*(set(t.buckling) for t in tables))
    okeys = set.intersection(*(set(t.onset) for t in tables))
    return HookLoadTable(mode=[m for t in tables for m in t.mode],
                         friction=np.concatenate([t.friction for t in tables]),
                         bit_depth_m=np.concatenate([t.bit_depth_m for t in tables]),
                         hook_load_n=np.concatenate([t.hook_load_n for t in tables]),
                         top_tension_n=np.concatenate([t.top_tension_n for t in tables]),
                         md_m=np.concatenate([pad(t.md_m) for t in tables]),
                         tension_n=np.concatenate([pad(t.tension_n) for t in tables]),
                         normal_force_n_per_m=np.concatenate([pad(t.normal_force_n_per_m) for t in tables]),
                         sinusoidal_critical_n=cat(lambda t: t.sinusoidal_critical_n),
                         helical_critical_n=cat(lambda t: t.helical_critical_n),
                         yield_force_n=cat(lambda t: t.yield_force_n),
                         buckling_state=cat(lambda t: t.buckling_state, -1),
                         buckling={k: np.concatenate([t.buckling[k] for t in tables]) for k in sorted(keys)},
                         onset={k: np.concatenate([t.onset[k] for t in tables]) for k in sorted(okeys)})
