"""`wormti run`, `wormti statics`, `wormti bench`."""

from __future__ import annotations

import time
from pathlib import Path

import click

from .common import (
    ARRANGEMENTS_EPILOG,
    case_options,
    echo_lines,
    emit_json,
    engine_options,
    fail,
    handles_errors,
    json_option,
    progress_bar,
    show,
    units_option,
)

DEFAULT_OUT_DIR = Path("wormti-results")
PROTOCOLS = {"sliding": "steady sliding at the ROP: the gain at constant surface load",
             "static_limit": "the paper's impending slack-off, friction at its static limit"}
HANG_UP_NOTE = ("note        static_limit: the tools-off string sits on the hang-up boundary; delta WOB includes the "
                "friction the tools release (drilling.initial_state = \"sliding\" gives the tools' own gain)")


def _load(case_path, sets):
    from wormti.model.casefile import load_case

    return load_case(case_path, list(sets))


@click.command(epilog=ARRANGEMENTS_EPILOG)
@click.argument("case_file", required=False, type=click.Path(dir_okay=False))
@case_options
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Results file (HDF5). Default: wormti-results/<case name>.h5")
@engine_options
@click.option("--plot/--no-plot", default=True, show_default=True,
              help="Also draw WOB against time next to the results (.png).")
@units_option
@json_option
@handles_errors
def run(case_file, sets, output, arch, threads, plot, unit_system, as_json):
    """Simulate CASE_FILE (TOML; default: the built-in 3000 m horizontal earthworm case) and write HDF5 results.

    The case runs with its tools-off baseline in the same batch; `delta_wob` is the mean WOB gain
    against it over the evaluation window [start_s + settle_s, duration_s].
    """
    from wormti.io.files import exclusive
    from wormti.io.results import write_results
    from wormti.simulate import provenance, simulate

    case, res = _load(case_file, sets)
    out = _results_path(case, output, plot)
    t0 = time.perf_counter()
    with exclusive(out, "results file"):  # a second run writing the same file is refused, not interleaved
        with progress_bar(case.numerics.n_steps, f"simulating {case.name}", enabled=not as_json) as update:
            results = simulate(case, arch=arch, threads=threads, progress=update)
        elapsed = time.perf_counter() - t0
        prov = provenance(res, arch)
        write_results(out, results, prov)
        fig_path = None
        if plot:
            from wormti.viz.canvas import save_figure
            from wormti.viz.wob import wob_figure

            results.attrs.update(prov)
            fig_path = save_figure(wob_figure(results, units=unit_system), out.with_suffix(".png"))
    s = results.summary(0)
    if as_json:
        emit_json({**s, "elapsed_s": elapsed, "engine_s": results.attrs["elapsed_s"], "arch": arch,
                   "output": str(out), "figure": str(fig_path) if fig_path else None, "case_hash": prov["case_hash"]})
        return
    _print_run(case, res, s, unit_system)
    click.echo(f"run time    {elapsed:10.2f} s    on {arch} (a first run also compiles the Taichi kernels, "
               "cached for later runs)")
    click.echo(f"results     {out}")
    if fig_path:
        click.echo(f"figure      {fig_path}")


def _results_path(case, output, plot: bool) -> Path:
    """The results file (-o, or wormti-results/<case name>.h5), checked writable and replaceable, with its
    figure's path when one is drawn, before anything runs."""
    from wormti.errors import WormtiError
    from wormti.io.files import check_writable
    from wormti.io.results import check_replaceable

    if output is None:
        try:
            DEFAULT_OUT_DIR.mkdir(exist_ok=True)
        except OSError as exc:
            fail(f"cannot create the results folder {str(DEFAULT_OUT_DIR)!r} ({exc.strerror}); choose a path with -o")
        output = DEFAULT_OUT_DIR / f"{case.name}.h5"
    out = check_writable(output)
    check_replaceable(out, "run")
    if plot:
        try:  # the figure goes next to the results: refuse before running, not after
            check_writable(out.with_suffix(".png"))
        except WormtiError as exc:
            fail(f"the figure: {exc}; or run with --no-plot")
    return out


def _print_run(case, res: dict, s: dict, unit_system: str) -> None:
    """The run's summary (`Results.summary`): start, top force, WOB over the window, baseline, friction, gain, a
    turning string's rotation, torque and toolface, and buckling, forces in the unit system's."""
    from wormti.analysis.turning import rotation_lines
    from wormti.units import display_unit

    f_unit, kn = display_unit("N", unit_system)
    click.echo(f"case        {case.name}  ({res['tools']['arrangement']}, "
               f"{len(case.tools.shaker_positions_m)} shaker(s))")
    protocol = s["initial_state"]
    applied = "the initial state's own" if s["top_force_n"] == s["hook_load_n"] else \
        f"set; the initial state's is {s['hook_load_n'] * kn:.1f} {f_unit}"
    click.echo(f"start       {protocol:>10}      ({PROTOCOLS[protocol]})")
    click.echo(f"top force   {s['top_force_n'] * kn:10.1f} {f_unit}   ({applied}; negative = push at the top)")
    window = f"{case.eval_start_s:g}-{case.numerics.duration_s:g} s"
    click.echo(f"WOB mean    {s['wob_mean_n'] * kn:10.1f} {f_unit}   over {window}")
    click.echo(f"WOB min/max {s['wob_min_n'] * kn:10.1f} / {s['wob_max_n'] * kn:.1f} {f_unit}   "
               f"std {s['wob_std_n'] * kn:.1f} {f_unit}")
    click.echo(f"WOB drift   {s['wob_drift_n'] * kn:10.1f} {f_unit}   (window's 2nd half - 1st half: "
               f"{'steady' if s['steady'] else 'NOT steady: the warning below says what to try'})")
    click.echo(f"baseline    {s['baseline_wob_mean_n'] * kn:10.1f} {f_unit}   (tools off, same initial state)")
    axial = "axial " if "rotation_top" in s else ""  # a turning string: the friction's axial component
    click.echo(f"friction    {s['effective_friction']:10.3f}      effective over the window "
               f"({axial}friction / contact force; mu_d = {s['friction_dynamic']:g})")
    click.echo(f"delta WOB   {s['delta_wob_n'] * kn:10.1f} {f_unit}")
    echo_lines(rotation_lines(s, unit_system))
    if s.get("helical_length_m") is not None:
        hf = s.get("max_helical_fraction")
        line = buckling_line(s, unit_system, "buckling")
        click.echo(line.replace("buckling          ", "buckling    ", 1) + " at the window's min tension"
                   + (f"; helical up to {hf:.0%} of the window" if hf is not None else ""))
    if protocol == "static_limit":
        click.echo(HANG_UP_NOTE)


@click.command(epilog=ARRANGEMENTS_EPILOG)
@click.argument("case_file", required=False, type=click.Path(dir_okay=False))
@case_options
@units_option
@json_option
@handles_errors
def statics(case_file, sets, unit_system, as_json):
    """The initial state of CASE_FILE by its protocol (drilling.initial_state): steady sliding at the ROP
    (mu_d and drag uphole) or the paper's impending slack-off (mu_s uphole), and the hook load it implies."""
    from wormti.numerics.initial import initial_profile
    from wormti.units import RAD_TO_DEG, display_unit

    case, _ = _load(case_file, sets)
    p = initial_profile(case)
    if as_json:
        emit_json(p.to_json())
        return
    grid, st, fn = p.grid, p.state, p.normal_force_n_per_m
    (lu, lf), (fu, ff), (cu, cf) = (display_unit(u, unit_system) for u in ("m", "N", "N/m"))
    click.echo(f"case              {case.name}: {grid.n_nodes} nodes every {grid.h_m * lf:g} {lu}")
    click.echo(f"initial state     {p.protocol}  ({PROTOCOLS[p.protocol]})")
    click.echo(f"hook load         {st.hook_load_n * ff:10.1f} {fu:{max(4, len(fu) + 1)}s}(negative = push at the top)")
    click.echo(f"top displacement  {st.top_displacement_m * lf:10.4f} {lu:{max(4, len(lu) + 1)}s}(positive downhole)")
    click.echo(f"{'md (' + lu + ')':>9s}   {'tension (' + fu + ')':>12s}   {'contact force (' + cu + ')':>19s}   "
               "inclination (deg)")
    for i in p.table_nodes():
        click.echo(f"{grid.s_m[i] * lf:9.1f}   {st.node_tension_n[i] * ff:12.2f}   {fn[i] * cf:19.2f}   "
                   f"{grid.inc_rad[i] * RAD_TO_DEG:17.2f}")
    click.echo(buckling_line(p.buckling.row(), unit_system))
    if p.rotation is not None:
        qu, qf = display_unit("N m", unit_system)
        click.echo(f"rotation          the steady rotating slide at {case.drilling.rpm:g} rpm: surface torque "
                   f"{p.rotation.surface_torque_n_m * qf:.2f} {qu} (friction along the sliding velocity)")
    for row in p.rotating:
        click.echo(torsion_line(row, unit_system))


def torsion_line(row: dict, unit_system: str = "si") -> str:
    """One line of a turning T&D row (`HookLoadTable.rows()`): hook load, surface torque, torsional limits."""
    from wormti.units import display_unit

    (fu, ff), (qu, qf) = display_unit("N", unit_system), display_unit("N m", unit_system)
    q, h = row["surface_torque_n_m"], row["hook_load_n"]
    torque = "locked up" if q is None else f"surface torque {q * qf:.2f} {qu}"
    from wormti.numerics.loadcases import limit_flags

    flags = limit_flags(row)
    return (f"{row['mode']:<17} turning: hook load {h * ff:.1f} {fu}, {torque}; max Q/Q_y "
            f"{row['max_torsion_ratio']:.3f}, von Mises {row['max_von_mises_ratio']:.3f}"
            f"{'; ' + ', '.join(flags) + ' EXCEEDED' if flags else ''}")


def buckling_line(bk: dict, unit_system: str = "si", label: str = "buckling") -> str:
    """One line of a buckling summary (`numerics.buckling.BucklingSummary.row`), lengths in the unit system's."""
    from wormti.units import display_unit

    lu, lf = display_unit("m", unit_system)
    deepest = bk["deepest_helical_md_m"]
    where = f", deepest helical at {deepest * lf:.1f} {lu} MD" if deepest is not None else ""
    ratio = bk["max_compression_ratio"]
    return (f"{label:<17} sinusoidal {bk['sinusoidal_length_m'] * lf:.1f} {lu}, helical "
            f"{bk['helical_length_m'] * lf:.1f} {lu}{where}; max F/F_h {ratio:.3f}; yield "
            f"{'EXCEEDED' if bk['yielded'] else 'ok'} (max |T|/yield {bk['max_yield_ratio']:.3f})")


@click.command()
@click.option("--instances", type=click.IntRange(min=1), multiple=True,
              help="Batch size B (repeatable: one timing each). Default 1024 on the CPU; 1024, 8192 and 32768 "
                   "on a GPU arch.")
@click.option("--nodes", type=click.IntRange(min=8), default=None,
              help="Nodes N. Default 601 on the CPU, 841 (the 4200 m well at 5 m) on a GPU arch.")
@click.option("--steps", type=click.IntRange(min=1), default=2000, show_default=True)
@click.option("--reference-steps", type=click.IntRange(min=1), default=None,
              help="Steps timed on the NumPy reference (default: min(steps, 200)), on at most 1024 instances.")
@click.option("--block-threads", type=click.IntRange(32, 1024), default=None,
              help="GPU kernel: threads per block (one block per instance) at most; default 512.")
@click.option("--rotation", type=click.Choice(["fixed", "constant", "rocking"]), default="fixed", show_default=True,
              help="The bench batch's top drive (engineering.md §18); turning, the axial engine is timed on the same "
                   "batch with the top fixed too, and the ratio printed. With --cold: the default case's top drive.")
@click.option("--cold", is_flag=True,
              help="Instead: the wall time of `wormti run` on the default case with an empty kernel cache (a fresh "
                   "WORMTI_CACHE_DIR, as on a new machine) and right after it warm.")
@click.option("--repeats", type=click.IntRange(min=1), default=1, show_default=True,
              help="--cold: cold/warm pairs (medians printed).")
@engine_options
@json_option
@handles_errors
def bench(instances, nodes, steps, reference_steps, block_threads, rotation, cold, repeats, arch, threads, as_json):
    """Node-updates per second of the Taichi engine and of the NumPy reference on the same batch; with --cold, the
    first run's compile against the warm run."""
    from wormti.studies.bench import bench_lines, run_bench

    if cold:
        _cold(repeats, arch, threads, rotation, as_json)
        return

    # stages: building the batch, each batch size, the reference
    with progress_bar(0, "bench", enabled=not as_json, unit="stage") as update:
        r = run_bench(instances or None, nodes, steps, arch, threads, reference_steps, block_threads, update, rotation)
    show(as_json, r, bench_lines(r), width=10)


def _cold(repeats: int, arch: str, threads: int | None, rotation: str, as_json: bool) -> None:
    import sys

    from wormti.studies.coldstart import cold_command, cold_lines, cold_start

    command = cold_command(sys.executable, arch, threads, rotation)
    with progress_bar(repeats, "bench --cold", enabled=not as_json, unit="pair") as update:
        r = cold_start(command, repeats, update)
    show(as_json, r, cold_lines(r), width=10)
