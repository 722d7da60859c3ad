"""The string's rotation in the dynamics (engineering.md §18) as the reach and the optimiser state it: one line of
text and one JSON object, from a case's `Rotation`."""

from __future__ import annotations

import math

from ..model.rotation import Rotation, rotation_words


def rotation_text(rot: Rotation, amplitude_deg: float | None = None) -> str:
    """`model.rotation.rotation_words` of a case's rotation; "none (top fixed, bit free)" when the string does not
    turn. `amplitude_deg`: the rocking amplitude shown instead of the case's (an optimised one)."""
    if not rot.active:
        return "none (top fixed, bit free)"
    a = math.degrees(rot.amplitude_rad) if amplitude_deg is None else amplitude_deg
    return rotation_words(rot.top, rot.bit, a, rot.period_s, None, rot.start_s, rot.ramp_s)


def rotation_json(rot: Rotation) -> dict:
    """The rotation as a JSON object (the `[rotation]` keys that matter, the amplitude and period in effect)."""
    out: dict = {"active": rot.active, "top": rot.top, "bit": rot.bit}
    if rot.top == "rocking":
        out.update(rocking_amplitude_deg=float(math.degrees(rot.amplitude_rad)),
                   rocking_period_s=float(rot.period_s))
    if rot.active:
        out.update(start_s=rot.start_s, ramp_s=rot.ramp_s)
    return out
