"""The well: trajectory (vertical section, plan view) with the static tension and contact force along depth, the
buckling limits and pipe-body yield on the tension panel (engineering.md §14)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .. import analysis as an
from ..io.results import Results, stored_case
from ..units import RAD_TO_DEG, display_unit
from .canvas import instances_of, pyplot, set_title
from .labels import instance_label


def well_plot(res: Results, instances: Sequence[int] | None = None, title: str | None = None, units: str = "si"):
    """Trajectory (vertical section, plan view) with the static tension and contact force along depth;
    shakers marked (one marker line per instance and panel). The tension panel also draws the buckling limits
    -F_s, -F_h, the window's minimum tension, +-pipe-body yield, and shades (one instance) the stretches buckled
    at the window's minimum tension (engineering.md §14). Default instance: the first with tools. Returns
    (Figure, data), SI: the trajectory (trajectory_md_m, north_m, east_m, tvd_m, vertical_section_m) and each
    instance's profiles."""
    plt = pyplot()
    if instances is None:
        tools = np.flatnonzero(res.data["is_baseline"] == 0)
        instances = [int(tools[0]) if tools.size else 0]
    inst = instances_of(res, instances)
    case = stored_case(res)
    md_all = np.linspace(0.0, case.well.td_m, max(200, int(case.well.td_m / 5) + 1))
    xyz = case.well.position(md_all)
    north, east, tvd = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    az = float(np.arctan2(east[-1], north[-1])) if np.hypot(east[-1], north[-1]) > 1e-6 else case.well.azimuth_rad
    vs = north * np.cos(az) + east * np.sin(az)
    lf, (fu, ff) = display_unit("m", units)[1], display_unit("N", units)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), layout="constrained")
    (a_vs, a_plan), (a_t, a_f) = axes
    a_vs.plot(vs * lf, tvd * lf, color="k", lw=1.2, label="well")
    a_plan.plot(east * lf, north * lf, color="k", lw=1.2, label="well")
    data: dict[str, np.ndarray] = {"trajectory_md_m": md_all, "north_m": north, "east_m": east, "tvd_m": tvd,
                                   "vertical_section_m": vs}
    shared = np.ndim(res.md_m) == 1
    if shared:
        data["md_m"] = np.asarray(res.md_m)
    for i in inst:
        data.update(_instance_on(axes, res, i, case.well, az, units, shared, shade=len(inst) == 1))
    _dress(axes, az, np.ptp(east) < 1e-6 and np.ptp(north) < 1e-6, units)
    _yield_lines(a_t, res, inst, ff, fu)
    if len(inst) <= 8:
        a_t.legend(fontsize=7)
    for a in axes.flat:
        a.grid(alpha=0.3)
    note = " — trajectory of the base case" if res.columns else ""
    set_title(fig, f"Well {case.name}{note}", res.attrs, title, fig=True)
    return fig, data


def _instance_on(axes, res: Results, i: int, well, az: float, units: str, shared: bool,
                 shade: bool) -> dict[str, np.ndarray]:
    """Draw instance i's static tension (with its buckling limits) and contact force, and its shakers on every
    panel; returns the data drawn (SI)."""
    (a_vs, a_plan), (a_t, a_f) = axes
    (lf, ff, cf) = (display_unit(u, units)[1] for u in ("m", "N", "N/m"))
    md = an.md_of(res, i)
    lab = instance_label(res, i, units)
    tension, contact = res.data["static_tension_n"][i], res.data["static_normal_force_n_per_m"][i]
    (ln,) = a_t.plot(md * lf, tension * ff, lw=1.0, label=lab)
    a_f.plot(md * lf, contact * cf, lw=1.0, color=ln.get_color(), label=lab)
    data: dict[str, np.ndarray] = {} if shared else {f"md_m[{i}]": md}
    data[f"static_tension_n[{i}]"] = tension
    data.update(_buckling_limits_on(a_t, res, i, md, ln.get_color(), ff, lf, shade))
    data[f"static_normal_force_n_per_m[{i}]"] = contact
    pos = res.data["shaker_positions_m"][i]
    pos = pos[np.isfinite(pos)]
    if pos.size:
        p = well.position(pos)
        pvs = p[..., 0] * np.cos(az) + p[..., 1] * np.sin(az)
        ok = np.isfinite(md)
        mk = dict(ls="none", marker="v", ms=7, color=ln.get_color(), markeredgecolor="k", markeredgewidth=0.5)
        a_vs.plot(pvs * lf, p[..., 2] * lf, **mk, label=f"shakers #{i}")
        a_plan.plot(p[..., 1] * lf, p[..., 0] * lf, **mk, label=f"shakers #{i}")
        a_t.plot(pos * lf, np.interp(pos, md[ok], tension[ok]) * ff, **mk)
        a_f.plot(pos * lf, np.interp(pos, md[ok], contact[ok]) * cf, **mk)
        data[f"shaker_positions_m[{i}]"] = pos
    return data


def _dress(axes, az: float, vertical: bool, units: str) -> None:
    """Axis labels and panel titles; the trajectory panels at equal scale with their legends."""
    (a_vs, a_plan), (a_t, a_f) = axes
    (lu, _), (fu, _), (cu, _) = (display_unit(u, units) for u in ("m", "N", "N/m"))
    a_vs.invert_yaxis()
    a_vs.set_xlabel(f"vertical section along {az * RAD_TO_DEG % 360:.0f} deg azimuth ({lu})")
    a_vs.set_ylabel(f"true vertical depth ({lu})")
    a_vs.set_title("vertical section", fontsize=9)
    a_plan.set_xlabel(f"east ({lu})")
    a_plan.set_ylabel(f"north ({lu})")
    a_plan.set_title("plan view", fontsize=9)
    if vertical:
        a_plan.text(0.5, 0.5, "vertical well: no horizontal departure", transform=a_plan.transAxes, ha="center")
    for a in (a_vs, a_plan):
        a.set_aspect("equal", adjustable="datalim")
        a.legend(fontsize=7)
    a_t.set_xlabel(f"measured depth ({lu})")
    a_t.set_ylabel(f"static tension ({fu})")
    a_t.axhline(0, color="0.5", lw=0.6)
    a_t.set_title("initial static tension (negative = compression), buckling limits -F_s, -F_h;\n"
                  "shaded: sinusoidal / helical at the evaluation window's minimum tension", fontsize=8)
    a_f.set_xlabel(f"measured depth ({lu})")
    a_f.set_ylabel(f"static contact force ({cu})")
    a_f.set_title("initial contact force per length", fontsize=9)


def _has(res: Results, name: str, i: int) -> bool:
    return name in res.data and np.any(np.isfinite(np.asarray(res.data[name][i], dtype=float)))


def _buckling_limits_on(ax, res: Results, i: int, md: np.ndarray, color, ff: float, lf: float,
                        shade: bool) -> dict[str, np.ndarray]:
    """Draw instance i's -F_s, -F_h (and the window's minimum tension) on the tension axes, shading the
    stretches buckled at the window's minimum tension (when `shade`); returns the data drawn (SI)."""
    out: dict[str, np.ndarray] = {}
    if not _has(res, "helical_critical_n", i):
        return out
    fs, fh = res.data["sinusoidal_critical_n"][i], res.data["helical_critical_n"][i]
    ax.plot(md * lf, -fs * ff, "--", color=color, lw=0.8, label=f"-F_s sinusoidal #{i}")
    ax.plot(md * lf, -fh * ff, "-.", color=color, lw=0.8, label=f"-F_h helical #{i}")
    out.update({f"sinusoidal_critical_n[{i}]": fs, f"helical_critical_n[{i}]": fh})
    if _has(res, "min_tension_eval_n", i):
        tmin = res.data["min_tension_eval_n"][i]
        ax.plot(md * lf, tmin * ff, ":", color=color, lw=1.0, label=f"window min tension #{i}")
        out[f"min_tension_eval_n[{i}]"] = tmin
    if shade and "buckling_state" in res.data:
        st = np.asarray(res.data["buckling_state"][i], dtype=float)
        for state, alpha, name in ((1, 0.12, "sinusoidal"), (2, 0.3, "helical")):
            on = st == state
            edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
            for k, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
                ax.axvspan(md[a] * lf, md[b - 1] * lf, color="tab:red", alpha=alpha, lw=0,
                           label=f"{name} (window)" if k == 0 else None)
        out[f"buckling_state[{i}]"] = st
    return out


def _yield_lines(ax, res: Results, inst: Sequence[int], ff: float, fu: str) -> None:
    """+-pipe-body yield on the tension axes: drawn where it is on the scale of the loads, else named in a
    note (the smallest yield force of the instances)."""
    ys = [np.nanmin(res.data["yield_force_n"][i]) for i in inst if _has(res, "yield_force_n", i)]
    if not ys:
        return
    y = float(min(ys))
    lo, hi = ax.get_ylim()
    if y * ff <= 1.5 * max(abs(lo), abs(hi)):
        for sgn in (1, -1):
            ax.axhline(sgn * y * ff, color="k", lw=1.0, ls=(0, (1, 1)), label="+-pipe-body yield" if sgn > 0 else None)
    else:
        ax.text(0.99, 0.02, f"pipe-body yield +-{y * ff:.4g} {fu} (off scale)", transform=ax.transAxes, ha="right",
                va="bottom", fontsize=7)


