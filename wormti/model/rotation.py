"""The string's rotation in the dynamics (docs/spec/engineering.md §18): the top drive's and the bit's boundary."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InputError

TOP_MODES = ("fixed", "constant", "rocking")
"""`rotation.top`: held (no torsional state, the axial model), turning at `drilling.rpm`, or rocked back and forth."""
BIT_MODES = ("free", "motor", "rotating")
"""`rotation.bit`: no torque at the bit, a mud motor's reactive torque, or the bit turning with the string."""
POISSON_RATIO = 0.3
"""Steel's Poisson ratio: the shear modulus G = E / (2 (1 + nu)) of a section without `shear_modulus_pa`."""
ROCKING_AMPLITUDE_DEG = 360.0
"""The rocking amplitude when `rotation.top = "rocking"` does not give one: a full turn each way."""
ROCKING_PERIOD_S = 10.0
"""The rocking period when not given: a turn each way in about ten seconds, as rig crews rock."""


@dataclass(frozen=True)
class Rotation:
    """The torsional boundaries. `top`: fixed (theta = 0: the axial model, nothing torsional is advanced unless the
    bit is a motor), constant (omega ramps to `drilling.rpm` over `ramp_s` from `start_s`, held after), rocking
    (theta = A sin(2 pi (t - start_s) / P), its amplitude ramped over `ramp_s`). `bit`: free, motor (reactive
    torque `bit_torque_factor * WOB * D / 3` against the sense of rotation), rotating (that torque at most, against
    the bit's turning; held while the bit does not turn). `bit_diameter_m` None: the hole's at TD."""

    top: str = "fixed"
    bit: str = "free"
    ramp_s: float = 0.0
    start_s: float = 0.0
    rocking_amplitude_deg: float | None = None
    rocking_period_s: float | None = None
    bit_torque_factor: float = 0.25
    bit_diameter_m: float | None = None

    def __post_init__(self) -> None:
        if self.top not in TOP_MODES:
            raise InputError(f"rotation.top: {self.top!r} is not one of {', '.join(TOP_MODES)}")
        if self.bit not in BIT_MODES:
            raise InputError(f"rotation.bit: {self.bit!r} is not one of {', '.join(BIT_MODES)}")
        for name in ("ramp_s", "start_s", "bit_torque_factor"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"rotation.{name} must be finite and >= 0 (got {v:g})")
        if self.top != "rocking":
            for name in ("rocking_amplitude_deg", "rocking_period_s"):
                if getattr(self, name) is not None:
                    raise InputError(f"rotation.{name} is given but rotation.top = {self.top!r}; set "
                                     "rotation.top = \"rocking\" or remove it")
        if self.rocking_period_s is not None and not (math.isfinite(self.rocking_period_s)
                                                      and self.rocking_period_s > 0):
            raise InputError(f"rotation.rocking_period_s must be > 0 s (got {self.rocking_period_s:g}); "
                             "drillers rock with periods of 5 to 30 s")
        if self.rocking_amplitude_deg is not None and not (math.isfinite(self.rocking_amplitude_deg)
                                                           and self.rocking_amplitude_deg >= 0):
            raise InputError(f"rotation.rocking_amplitude_deg must be >= 0 degrees (got "
                             f"{self.rocking_amplitude_deg:g}); e.g. 360 for a turn each way")
        if self.bit_diameter_m is not None and not (math.isfinite(self.bit_diameter_m) and self.bit_diameter_m > 0):
            raise InputError(f"rotation.bit_diameter_m must be > 0 m (got {self.bit_diameter_m:g}); or omit it "
                             "for the hole's diameter at TD")

    @property
    def active(self) -> bool:
        """Whether the string has a torsional state (the static choice: rotation on in the kernel)."""
        return self.top != "fixed" or self.bit == "motor"

    @property
    def amplitude_rad(self) -> float:
        """The rocking amplitude A (rad); 0 unless rocking."""
        if self.top != "rocking":
            return 0.0
        deg = ROCKING_AMPLITUDE_DEG if self.rocking_amplitude_deg is None else self.rocking_amplitude_deg
        return math.radians(deg)

    @property
    def period_s(self) -> float:
        """The rocking period P (s); the default where not rocking (unused)."""
        return ROCKING_PERIOD_S if self.rocking_period_s is None else self.rocking_period_s


BIT_WORDS = {"free": "bit free", "motor": "mud motor at the bit", "rotating": "the bit turning with the string"}
"""How the bit's torsional boundary (`rotation.bit`) reads after the top's."""


def rotation_words(top: str, bit: str = "free", amplitude_deg: float | None = None, period_s: float | None = None,
                   rpm: float | None = None, start_s: float = 0.0, ramp_s: float = 0.0) -> str:
    """A rotation in words, the one wording of the printouts: "rocking +-360 deg every 10 s, ramped over 5 s (bit
    free)", "turning at 60 rpm (mud motor at the bit)", "top fixed (mud motor at the bit)". `rpm` None: "at
    drilling.rpm"; an unknown amplitude or period "?"."""
    when = [f"from {start_s:g} s"] * (start_s > 0) + [f"ramped over {ramp_s:g} s"] * (ramp_s > 0)
    tail = "".join(", " + w for w in when)
    if top == "rocking":
        text = f"rocking +-{_g(amplitude_deg)} deg every {_g(period_s)} s{tail}"
    elif top == "constant":
        text = f"turning at {'drilling.rpm' if rpm is None else f'{rpm:g} rpm'}{tail}"
    else:
        text = f"top {top}"
    return f"{text} ({BIT_WORDS.get(bit, f'bit {bit}')})"


def _g(v: float | None) -> str:
    return "?" if v is None else f"{v:g}"
