"""A turning run's outputs in words (engineering.md §18): the top's rocking or rotation, the surface torque and the
toolface excursion, as the (label, text) lines `wormti run` prints under its summary."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..model.rotation import rotation_words
from ..units import display_unit


def rotation_text(s: Mapping[str, Any]) -> str:
    """`model.rotation.rotation_words` of a turning instance's summary (`Results.rotation_summary`)."""
    return rotation_words(s["rotation_top"], s.get("rotation_bit", "free"), s.get("rocking_amplitude_deg"),
                          s.get("rocking_period_s"), s.get("rotary_speed_rpm"), s.get("rotation_start_s") or 0.0,
                          s.get("rotation_ramp_s") or 0.0)


def rotation_lines(s: Mapping[str, Any], unit_system: str = "si") -> list[tuple[str, str]]:
    """The (label, text) lines of a run's summary `s` (`Results.summary`) for a turning instance: its rotation, the
    window's mean and peak surface torque (kN m; field: kft lbf) and the toolface excursion; [] when it does not
    turn (a summary without `rotation_top`)."""
    if "rotation_top" not in s:
        return []
    qu, qf = display_unit("N m", unit_system)
    fu, ff = display_unit("N", unit_system)
    mean, peak = (_scaled(s.get(k), qf) for k in ("surface_torque_mean_n_m", "surface_torque_max_n_m"))
    held = s.get("held_top_wob_n")
    gain = [] if held is None else [(
        "turning gain", f"{(s['baseline_wob_mean_n'] - held) * ff:10.1f} {fu}   the rotation alone (the tools-off run) "
                        f"over the held top's {held * ff:.1f} {fu} (the sliding start: the same surface load)")]
    return [("rotation", rotation_text(s)), *gain,
            ("torque", f"{mean:10.2f} {qu}   mean surface torque over the window; peak |torque| {peak:.2f} {qu}"),
            ("toolface", f"{_scaled(s.get('toolface_excursion_deg'), 1.0):10.1f} deg    the bit's largest turn "
                         "from its angle at the window start")]


def _scaled(v, f: float) -> float:
    return float("nan") if v is None else v * f


