"""The string's rotation in the dynamics (engineering.md §18) as the reach and the optimiser state it: one line of
text and one JSON object, from a case's `Rotation`."""

from __future__ import annotations

import math

from ..model.rotation import Rotation


def rotation_text(rot: Rotation, amplitude_deg: float | None = None) -> str:
    """The rotation in words: "rocking +-360 deg every 10 s (bit free)"; "none (top fixed, bit free)" when the string
    does not turn. `amplitude_deg`: the rocking amplitude shown instead of the case's (an optimised one)."""
    if not rot.active:
        return "none (top fixed, bit free)"
    when = []
    if rot.start_s > 0:
        when.append(f"from {rot.start_s:g} s")
    if rot.ramp_s > 0:
        when.append(f"ramped over {rot.ramp_s:g} s")
    tail = f", {', '.join(when)}" if when else ""
    if rot.top == "rocking":
        a = math.degrees(rot.amplitude_rad) if amplitude_deg is None else amplitude_deg
        top = f"rocking +-{a:g} deg every {rot.period_s:g} s{tail}"
    elif rot.top == "constant":
        top = f"turning at drilling.rpm{tail}"
    else:
        top = "top fixed"
    return f"{top} (bit {rot.bit})"


def rotation_json(rot: Rotation) -> dict:
    """The rotation as a JSON object (the `[rotation]` keys that matter, the amplitude and period in effect)."""
    out: dict = {"active": rot.active, "top": rot.top, "bit": rot.bit}
    if rot.top == "rocking":
        out.update(rocking_amplitude_deg=float(math.degrees(rot.amplitude_rad)),
                   rocking_period_s=float(rot.period_s))
    if rot.active:
        out.update(start_s=rot.start_s, ramp_s=rot.ramp_s)
    return out
