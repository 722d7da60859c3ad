"""Drill-string sections, top to bit (drill pipe, heavy-weight pipe, collars)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .. import units
from ..errors import InputError
from .rotation import POISSON_RATIO

GRADE_YIELD_PSI = {"E-75": 75_000.0, "X-95": 95_000.0, "G-105": 105_000.0, "S-135": 135_000.0}
"""API drill-pipe grades: minimum yield strength (psi)."""


@dataclass(frozen=True)
class Section:
    """One pipe section. `length_m = None` (on one section of the string) fills the string to TD."""

    od_m: float = 0.127
    id_m: float = 0.1086
    density_kg_m3: float = 7850.0
    youngs_modulus_pa: float = 210e9
    length_m: float | None = None
    grade: str = "G-105"
    yield_strength_pa: float = 0.0
    """Pipe-body yield strength; 0: the grade's."""
    tool_joint_od_m: float = 0.0
    """Tool-joint OD (engineering.md §14); 0: none (the body OD). It sets the radial clearance for buckling and
    the torque's contact radius (engineering.md §17); stiffness, weight and yield stay the body's."""
    make_up_torque_n_m: float | None = None
    """The joints' make-up torque (N m); None: not given. A node whose torque exceeds it is flagged (engineering.md
    §17.5)."""
    shear_modulus_pa: float | None = None
    """Shear modulus G (Pa) of the torsional dynamics (engineering.md §18); None: E / (2 (1 + nu)), nu = 0.3."""

    def __post_init__(self) -> None:
        if self.shear_modulus_pa is not None and not (0 < self.shear_modulus_pa < math.inf):
            raise InputError(f"string.sections.shear_modulus_pa must be > 0 Pa (got {self.shear_modulus_pa:g}); "
                             "e.g. 80.8e9 for steel, or omit it for E / 2.6")
        if self.grade not in GRADE_YIELD_PSI:
            raise InputError(f"string.sections.grade {self.grade!r}: choose one of {', '.join(GRADE_YIELD_PSI)} "
                             "or give yield_strength_pa")
        if not (self.yield_strength_pa >= 0):
            raise InputError("string.sections.yield_strength_pa must be >= 0 Pa (0: the grade's)")
        if self.length_m is not None and not (self.length_m > 0):
            raise InputError(
                f"string.sections.length_m must be > 0 m (got {self.length_m:g}); or omit it on one section to fill "
                "to TD"
            )
        if not (self.od_m > 0):
            raise InputError(f"string.sections.od_m must be > 0 m (got {self.od_m:g}); give the OD in metres")
        if not (0 <= self.id_m < self.od_m):
            raise InputError(
                f"string.sections.id_m must satisfy 0 <= id_m < od_m (got id {self.id_m:g} m, od {self.od_m:g} m)"
            )
        if not (self.tool_joint_od_m == 0 or self.tool_joint_od_m >= self.od_m):
            raise InputError(f"string.sections.tool_joint_od_m must be at least od_m ({self.od_m:g} m) or 0 (no tool "
                             f"joint; got {self.tool_joint_od_m:g} m)")
        if self.make_up_torque_n_m is not None and not (0 <= self.make_up_torque_n_m < math.inf):
            raise InputError(f"string.sections.make_up_torque_n_m must be a finite torque >= 0 N m (got "
                             f"{self.make_up_torque_n_m:g}); e.g. \"30 kft*lbf\"")
        if not (self.density_kg_m3 > 0):
            raise InputError("string.sections.density_kg_m3 must be > 0")
        if not (self.youngs_modulus_pa > 0):
            raise InputError("string.sections.youngs_modulus_pa must be > 0 (in Pa, e.g. 210e9 for steel)")

    @staticmethod
    def id_from_weight_m(od_m: float, weight_kg_per_m: float, density_kg_m3: float) -> float:
        """The bore (m) of a pipe given by OD and weight per length w (kg/m, e.g. "19.5 lb/ft"), so that the
        section's steel (density rho) weighs w: area = w / rho, ID = sqrt(OD^2 - 4 w / (pi rho)).

        A catalogue's nominal weight includes upsets and tool joints, so the ID derived from it is a little
        smaller than the pipe body's (5 in 19.5 lb/ft at 7850 kg/m3: 4.21 in against API's 4.276 in) and the
        string a little heavier, as the nominal weight says; give id_m for the body's bore instead."""
        inner = od_m**2 - 4.0 * weight_kg_per_m / (math.pi * density_kg_m3)
        if not (weight_kg_per_m > 0 and inner >= 0):
            raise InputError(f"string.sections.weight_kg_per_m must be > 0 and at most the weight of a solid bar "
                             f"of od_m {od_m:g} m ({math.pi / 4 * od_m**2 * density_kg_m3:.4g} kg/m); "
                             f"got {weight_kg_per_m:g} kg/m")
        return math.sqrt(inner)

    @property
    def area_m2(self) -> float:
        return math.pi / 4 * (self.od_m**2 - self.id_m**2)

    @property
    def yield_stress_pa(self) -> float:
        """Pipe-body yield strength sigma_y (Pa): the one given, else the grade's."""
        return self.yield_strength_pa or GRADE_YIELD_PSI[self.grade] * units.PSI_TO_PA

    @property
    def yield_force_n(self) -> float:
        """Pipe-body yield force sigma_y A (N)."""
        return self.yield_stress_pa * self.area_m2

    @property
    def polar_moment_m4(self) -> float:
        """Polar second moment of the pipe body J = pi (OD^4 - ID^4) / 32 (m^4)."""
        return math.pi * (self.od_m**4 - self.id_m**4) / 32

    @property
    def torsional_yield_n_m(self) -> float:
        """Pipe-body torsional yield Q_y = (sigma_y / sqrt 3) J / (OD / 2) (N m): the torque at which the outer
        fibre's shear reaches von Mises' shear yield (engineering.md §17.5)."""
        return self.yield_stress_pa / math.sqrt(3.0) * self.polar_moment_m4 / (self.od_m / 2)

    @property
    def clearance_od_m(self) -> float:
        """The OD that touches the hole: the tool joint's when given, else the body's (m)."""
        return self.tool_joint_od_m or self.od_m

    @property
    def contact_radius_m(self) -> float:
        """The radius at which the string touches the wall, the torque's lever arm (m, engineering.md §17)."""
        return self.clearance_od_m / 2

    @property
    def bore_area_m2(self) -> float:
        return math.pi / 4 * self.id_m**2

    @property
    def bar_wave_speed_m_s(self) -> float:
        return math.sqrt(self.youngs_modulus_pa / self.density_kg_m3)

    @property
    def shear_modulus_in_use_pa(self) -> float:
        """G (Pa): the one given, else E / (2 (1 + nu)) with steel's Poisson ratio."""
        return self.shear_modulus_pa or self.youngs_modulus_pa / (2.0 * (1.0 + POISSON_RATIO))

    @property
    def torsional_wave_speed_m_s(self) -> float:
        """c_t = sqrt(G / rho) (m/s)."""
        return math.sqrt(self.shear_modulus_in_use_pa / self.density_kg_m3)


@dataclass(frozen=True)
class DrillString:
    """Ordered sections, top (surface) to bit."""

    sections: tuple[Section, ...] = (Section(),)

    def __post_init__(self) -> None:
        if not self.sections:
            raise InputError("string.sections: give at least one section")
        free = [i for i, sec in enumerate(self.sections) if sec.length_m is None]
        if len(free) > 1:
            raise InputError(f"string.sections {', '.join(map(str, free))} omit length_m; only one section may "
                             "(it fills the string to TD): give the others' lengths")

    def boundaries_m(self, td_m: float) -> list[tuple[float, float, Section]]:
        """(top_md, bottom_md, section) for each section, top to bit; the one section without a length (any,
        usually the drill pipe at the top) takes what the others leave of `td_m`."""
        given = sum(float(sec.length_m) for sec in self.sections if sec.length_m is not None)
        free = [i for i, sec in enumerate(self.sections) if sec.length_m is None]
        if not free and abs(given - td_m) > 1e-6:
            raise InputError(f"string.sections: lengths add up to {given:g} m but well.td_m is {td_m:g} m; "
                             "omit length_m on one section (usually the top one) to fill to TD")
        if free and given >= td_m - 1e-9:
            raise InputError(f"string.sections: the sections with a length add up to {given:g} m, at or beyond TD "
                             f"{td_m:g} m, leaving nothing for section {free[0]}; shorten them")
        out = []
        top = 0.0
        for i, sec in enumerate(self.sections):
            last = i == len(self.sections) - 1
            bottom = td_m if last else top + (td_m - given if sec.length_m is None else float(sec.length_m))
            out.append((top, bottom, sec))
            top = bottom
        return out
