"""Named unit conversions, used only at the edges (case files, survey import, plot labels)."""

from __future__ import annotations

import math

FT_TO_M = 0.3048
DEG_TO_RAD = math.pi / 180.0
RAD_TO_DEG = 180.0 / math.pi
LBF_TO_N = 4.4482216152605
PSI_TO_PA = 6894.757293168
PPG_TO_KG_M3 = 119.826427
N_TO_KN = 1e-3
PA_TO_MPA = 1e-6
G_M_S2 = 9.81
"""Gravity used throughout the model (spec §2)."""

# survey CSV header suffixes -> factor to SI (m or rad)
LENGTH_SUFFIXES = {"m": 1.0, "ft": FT_TO_M}
ANGLE_SUFFIXES = {"deg": DEG_TO_RAD, "rad": 1.0}


def deg_per_30m_to_rad_per_m(rate_deg_per_30m: float) -> float:
    """Build rate in deg/30 m (oilfield habit) -> rad/m."""
    return rate_deg_per_30m * DEG_TO_RAD / 30.0


def unit_of_key(key: str) -> str:
    """The unit of a dotted case key, read off its name's suffix ("tools.frequency_hz" -> "Hz"; "1" if none)."""
    name = key.split(".")[-1]
    # longer suffixes first (_pa_s before _s, _n_s_m2 before _m2)
    for suffix, unit in (("_deg_per_30m", "deg/30m"), ("_n_s_m2", "N s/m2"), ("_pa_s", "Pa s"),
                         ("_kg_m3", "kg/m3"), ("_m_s", "m/s"),
                         ("_pa", "Pa"), ("_hz", "Hz"), ("_deg", "deg"), ("_m2", "m2"), ("_m", "m"), ("_s", "s"),
                         ("_n", "N")):
        if name.endswith(suffix):
            return unit
    return "1"
