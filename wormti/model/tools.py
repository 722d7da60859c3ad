"""Vibration tools: shakers, the hydraulic pulse generator, arrangements and pulse shapes (spec §7)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

ARRANGEMENTS = ("none", "single", "multi", "earthworm")
PULSE_SHAPES = ("sine", "positive_half", "offset_25_75")
SINE, POSITIVE_HALF, OFFSET_25_75 = range(len(PULSE_SHAPES))
"""Index of each pulse shape in PULSE_SHAPES: batches and kernels carry the index."""


@dataclass(frozen=True)
class Tools:
    """The tool layout. Positions are measured depths (m) of the shaker centres, any order."""

    arrangement: str = "none"
    shaker_positions_m: tuple[float, ...] = ()
    shaker_length_m: float = 5.0
    carrying_area_m2: float | str = "bore"
    pressure_amplitude_pa: float = 4e6
    frequency_hz: float = 24.0
    start_s: float = 0.5
    pulse_shape: str = "sine"

    def __post_init__(self) -> None:
        if self.arrangement not in ARRANGEMENTS:
            raise InputError(f"tools.arrangement: {self.arrangement!r} is not one of {', '.join(ARRANGEMENTS)}")
        if self.pulse_shape not in PULSE_SHAPES:
            raise InputError(f"tools.pulse_shape: {self.pulse_shape!r} is not one of {', '.join(PULSE_SHAPES)}")
        if not (self.shaker_length_m > 0):
            raise InputError(f"tools.shaker_length_m must be > 0 m (got {self.shaker_length_m:g})")
        if isinstance(self.carrying_area_m2, str):
            if self.carrying_area_m2 != "bore":
                raise InputError('tools.carrying_area_m2 must be a number (m2) or "bore"')
        elif not (self.carrying_area_m2 > 0):
            raise InputError("tools.carrying_area_m2 must be > 0 m2 or \"bore\"")
        if not (self.pressure_amplitude_pa >= 0):
            raise InputError("tools.pressure_amplitude_pa must be >= 0 Pa (e.g. 4e6 for 4 MPa)")
        if not (self.frequency_hz > 0):
            raise InputError("tools.frequency_hz must be > 0 Hz")
        if not (self.start_s >= 0):
            raise InputError("tools.start_s must be >= 0 s")
        n = len(self.shaker_positions_m)
        if self.arrangement == "none" and n:
            raise InputError(
                'tools.shaker_positions_m given but tools.arrangement = "none"; choose single, multi or earthworm'
            )
        if self.arrangement == "single" and n != 1:
            raise InputError(f'tools.arrangement = "single" takes exactly one shaker position (got {n})')
        if self.arrangement in ("multi", "earthworm") and n < 1:
            raise InputError(f'tools.arrangement = "{self.arrangement}" needs tools.shaker_positions_m')
        xs = sorted(self.shaker_positions_m)
        for a, b in zip(xs, xs[1:]):
            if b - a < self.shaker_length_m:
                raise InputError(
                    f"tools.shaker_positions_m: shakers at {a:g} m and {b:g} m overlap "
                    f"(centres closer than shaker_length_m = {self.shaker_length_m:g} m); move them apart"
                )

    @property
    def active(self) -> bool:
        return self.arrangement != "none" and bool(self.shaker_positions_m)

    def check_inside(self, length_m: float) -> None:
        """Every shaker's whole length must lie between the top (0) and the bit (`length_m`)."""
        half = self.shaker_length_m / 2
        for x in self.shaker_positions_m:
            if x - half < 0 or x + half > length_m:
                raise InputError(
                    f"tools.shaker_positions_m: shaker at {x:g} m reaches outside the string (0..{length_m:g} m "
                    f"with shaker_length_m {self.shaker_length_m:g}); place it within "
                    f"[{half:g}, {length_m - half:g}] m"
                )

    def generator_distances_m(self) -> tuple[float, ...]:
        """Distance `z` uphole from the pulse's generator to each shaker, in the order of `shaker_positions_m`."""
        if self.arrangement == "earthworm":
            x_g = max(self.shaker_positions_m)
            return tuple(x_g - x for x in self.shaker_positions_m)
        return tuple(0.0 for _ in self.shaker_positions_m)


def attenuation_per_m(frequency_hz: float, pulse_speed_m_s: float, inner_diameter_m: float,
                      plastic_viscosity_pa_s: float, mud_density_kg_m3: float) -> float:
    """beta (1/m) of Eq 14: viscous loss of a pressure wave in a fluid-filled pipe."""
    return (2.0 / (pulse_speed_m_s * inner_diameter_m)) * math.sqrt(
        math.pi * plastic_viscosity_pa_s * frequency_hz / mud_density_kg_m3
    )


def pulse_of(shape, s):
    """P/P0 of pulse shape index `shape` (scalars or arrays) from s = sin(2 pi f t): sine s, positive half
    max(s, 0), offset 0.5 + s (spec §7). The reference uses this; the kernels' `pulse_of` mirrors it."""
    return np.where(shape == POSITIVE_HALF, np.maximum(s, 0.0), np.where(shape == OFFSET_25_75, 0.5 + s, s))
