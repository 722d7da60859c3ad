"""The paper's figures 4-11, one function per study: (store, folder) -> [(file name, caption)]."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from wormti.analysis import arrangement_label, source_title
from wormti.io.results import Results
from wormti.viz.canvas import save_figure
from wormti.viz.optimization import optimization_plot
from wormti.viz.profile import profile_plot
from wormti.viz.sweep import sweep_plot
from wormti.viz.wob import wob_plot

from .claims import BHA, DEFAULT_DRAG, DRAG_KEY, PAPER_OPTIMUM_M

Saved = list[tuple[str, str]]


def pick_drag(res: Results) -> np.ndarray:
    """Instances (tools on and baselines) at the default drag, or the middle drag value."""
    if DRAG_KEY not in res.columns:
        return np.arange(res.n_instances)
    d = res.data["drag_n_s_m2"]
    vals = np.unique(d)
    v = DEFAULT_DRAG if np.any(np.isclose(vals, DEFAULT_DRAG)) else vals[len(vals) // 2]
    return np.flatnonzero(np.isclose(d, v))


def _saver(outdir: Path, out: Saved) -> Callable:
    def save(fig, name, caption):
        save_figure(fig, outdir / name)
        out.append((name, caption))

    return save


def _context(res: Results) -> tuple[np.ndarray, str, str]:
    """(instances at the shown drag, ' at drag ...' or '', the source title)."""
    sel = pick_drag(res)
    dtag = f" at drag {res.data['drag_n_s_m2'][sel[0]]:g} N s/m2" if DRAG_KEY in res.columns else ""
    return sel, dtag, source_title(res.attrs)


def _tools_on(res: Results, sel) -> list[int]:
    return [i for i in sel if not res.data["is_baseline"][i]]


def _hue_drag(res: Results) -> str | None:
    return DRAG_KEY if DRAG_KEY in res.columns else None


def arrangements(res: Results, outdir: Path) -> Saved:
    out: Saved = []
    save = _saver(outdir, out)
    sel, dtag, st = _context(res)
    labels = [("tools off (baseline)" if res.data["is_baseline"][i] else
               BHA.get(arrangement_label(res, i), arrangement_label(res, i))) for i in sel]
    save(wob_plot(res, sel, title=f"Fig 4 — WOB of the vibration manners{dtag} — {st}", labels=labels)[0],
         "fig4_wob_arrangements.png", f"Fig 4: WOB against time of BHA-1..4{dtag}")
    tools = _tools_on(res, sel)
    lab2 = [lb for i, lb in zip(sel, labels) if not res.data["is_baseline"][i]]
    save(profile_plot(res, tools, "velocity", title=f"Fig 5 — velocity along the string{dtag} — {st}",
                      labels=lab2)[0], "fig5_velocity.png", f"Fig 5: max and RMS velocity along the string{dtag}")
    save(profile_plot(res, tools, "acceleration", title=f"Fig 6 — acceleration along the string{dtag} — {st}",
                      labels=lab2)[0], "fig6_acceleration.png",
         f"Fig 6: max and RMS acceleration along the string{dtag}")
    return out


def amplitude(res: Results, outdir: Path) -> Saved:
    out: Saved = []
    save = _saver(outdir, out)
    sel, dtag, st = _context(res)
    save(sweep_plot(res, "wob_mean_n", x="tools.pressure_amplitude_pa", hue=_hue_drag(res),
                    title=f"Fig 7A — mean WOB against pulse amplitude (24 Hz) — {st}")[0],
         "fig7a_amplitude.png", "Fig 7A: mean WOB against pulse amplitude at 24 Hz, one line per drag")
    save(wob_plot(res, sel, title=f"Fig 7A (time series){dtag} — {st}")[0], "fig7a_wob_time.png",
         f"Fig 7A: WOB against time for each amplitude{dtag}")
    return out


def frequency(res: Results, outdir: Path) -> Saved:
    out: Saved = []
    _, _, st = _context(res)
    fig, _ = sweep_plot(res, "wob_mean_n", x="tools.frequency_hz", hue=_hue_drag(res),
                        title=f"Fig 7B — mean WOB against frequency (2 MPa) — {st}")
    fig.axes[0].axvline(96.0, ls=":", color="0.3", label="the paper's optimum (96 Hz)")
    fig.axes[0].legend(fontsize=8)
    _saver(outdir, out)(fig, "fig7b_frequency.png", "Fig 7B: mean WOB against pulse frequency at 2 MPa, one line "
                        "per drag (dotted: the paper's optimum, 96 Hz)")
    return out


def wriggle(res: Results, outdir: Path) -> Saved:
    out: Saved = []
    sel, dtag, st = _context(res)
    inst = sel[res.data["is_baseline"][sel] == 0]
    _saver(outdir, out)(
        sweep_plot(res, "delta_wob_n", x="tools.pressure_amplitude_pa", hue="tools.frequency_hz", instances=inst,
                   title=f"Fig 8 — WOB gain against amplitude at 2/6/10 Hz{dtag} — {st}")[0],
        "fig8_wriggle.png", f"Fig 8: delta WOB against pulse amplitude, one line per frequency{dtag}")
    return out


def _wob_and_acceleration(n: int, what: str) -> Callable[[Results, Path], Saved]:
    """Figs 9 and 10: WOB against time (A) and acceleration along the string (B/C) for each value of `what`."""

    def draw(res: Results, outdir: Path) -> Saved:
        out: Saved = []
        save = _saver(outdir, out)
        sel, dtag, st = _context(res)
        save(wob_plot(res, sel, title=f"Fig {n}A — WOB for each {what}{dtag} — {st}")[0], f"fig{n}a_wob.png",
             f"Fig {n}A: WOB against time for each {what}{dtag}")
        save(profile_plot(res, _tools_on(res, sel), "acceleration",
                          title=f"Fig {n}B/C — acceleration along the string{dtag} — {st}")[0],
             f"fig{n}bc_acceleration.png", f"Fig {n}B/C: max and RMS acceleration along the string{dtag}")
        return out

    return draw


spacing = _wob_and_acceleration(9, "shaker spacing")
phase_lag = _wob_and_acceleration(10, "phase lag (pulse speed)")


def optimization(record, outdir: Path) -> Saved:
    """Fig 11 from an optimisation record (tables, attrs, runs)."""
    out: Saved = []
    tables, attrs, runs = record
    fig, _ = optimization_plot(tables, attrs, runs, title=f"Fig 11 — {source_title(attrs)}",
                               paper_positions_m=PAPER_OPTIMUM_M)
    _saver(outdir, out)(fig, "fig11_optimization.png", "Fig 11: WOB before/after optimisation, shaker positions and "
                        "the objective against iteration (dashed: the paper's optimum 2684 / 3300 / 3921 m)")
    return out
