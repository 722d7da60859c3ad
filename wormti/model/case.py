"""Case = well + string + fluid + friction + drilling + tools + numerics (all SI, frozen, validated)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import InputError
from .drillstring import DrillString
from .rotation import Rotation
from .tools import Tools
from .well import Well

FRICTION_LAWS = ("stick_slip", "seed_literal")
NORMAL_FORCE_SIGNS = ("physical", "seed")
BUCKLING_CONTACTS = ("none", "helical")
"""`friction.buckling_contact`: "helical" adds Mitchell's helical contact force where the compression exceeds the
helical limit (engineering.md §14)."""
ROTATING_FRICTION_MAX = 2.0
"""Upper bound of `friction.rotating` (and of the calibration's fit): no drilling friction factor comes near it."""
BIT_BCS = ("unilateral", "dirichlet")
INITIAL_STATES = ("static_limit", "sliding")
"""Starting protocols (engineering.md §11): the paper's impending slack-off, or steady sliding at the ROP."""


@dataclass(frozen=True)
class Fluid:
    density_kg_m3: float = 1200.0
    plastic_viscosity_pa_s: float = 0.02
    pulse_speed_m_s: float = 1200.0
    drag_n_s_m2: float = 50.0
    torsional_drag_n_m_s: float | None = None
    """The mud's drag on the string's rotation, torque per length per angular velocity (N m s per m per rad, per
    node times its cell); None: the laminar Couette drag from `plastic_viscosity_pa_s` (engineering.md §18)."""

    def __post_init__(self) -> None:
        if self.torsional_drag_n_m_s is not None and not (0 <= self.torsional_drag_n_m_s < math.inf):
            raise InputError(f"fluid.torsional_drag_n_m_s must be a finite drag >= 0 N m s/m (got "
                             f"{self.torsional_drag_n_m_s:g}); or omit it for the laminar Couette drag")
        if not (self.density_kg_m3 >= 0):
            raise InputError("fluid.density_kg_m3 must be >= 0 (mud density, e.g. 1200)")
        if not (self.plastic_viscosity_pa_s >= 0):
            raise InputError("fluid.plastic_viscosity_pa_s must be >= 0 Pa s")
        if not (self.pulse_speed_m_s > 0):
            raise InputError("fluid.pulse_speed_m_s must be > 0 m/s (pressure-wave speed in the pipe, e.g. 1200)")
        if not (self.drag_n_s_m2 >= 0):
            raise InputError("fluid.drag_n_s_m2 must be >= 0 N s/m2")


@dataclass(frozen=True)
class Friction:
    static: float = 0.35
    dynamic: float = 0.25
    law: str = "stick_slip"
    normal_force_sign: str = "physical"
    buckling_contact: str = "none"
    rotating: float | None = None
    """The friction factor of the rotating load cases (rotating, drilling, reaming, backreaming; engineering.md
    §17.6), in place of the hole sections' dynamic coefficient; None: theirs."""

    def __post_init__(self) -> None:
        if self.rotating is not None and not (0.0 <= self.rotating <= ROTATING_FRICTION_MAX):
            raise InputError(f"friction.rotating must be from 0 to {ROTATING_FRICTION_MAX:g} (got {self.rotating:g}); "
                             "or omit it to use the dynamic coefficient")
        if not (self.static >= 0 and self.dynamic >= 0):
            raise InputError("friction.static and friction.dynamic must be >= 0")
        if self.dynamic > self.static:
            raise InputError(
                f"friction.dynamic ({self.dynamic:g}) must not exceed friction.static ({self.static:g}); lower it "
                "(in a sweep: narrow its range below friction.static's)"
            )
        if self.law not in FRICTION_LAWS:
            raise InputError(f"friction.law: {self.law!r} is not one of {', '.join(FRICTION_LAWS)}")
        if self.normal_force_sign not in NORMAL_FORCE_SIGNS:
            raise InputError(
                f"friction.normal_force_sign: {self.normal_force_sign!r} is not one of {', '.join(NORMAL_FORCE_SIGNS)}"
            )

        if self.buckling_contact not in BUCKLING_CONTACTS:
            raise InputError(f"friction.buckling_contact: {self.buckling_contact!r} is not one of "
                             f"{', '.join(BUCKLING_CONTACTS)}")

    @property
    def sign(self) -> float:
        """+1 for the physical contact-force reading, -1 for the paper's printed sign (spec §3)."""
        return 1.0 if self.normal_force_sign == "physical" else -1.0


@dataclass(frozen=True)
class Drilling:
    rop_m_s: float = 0.001
    bit_bc: str = "unilateral"
    initial_wob_n: float = 0.0
    top_force_n: float | str = "static"
    initial_state: str = "sliding"
    block_weight_n: float = 0.0
    """The travelling block's weight, added to the top tension to give the hook load a weight indicator shows
    (engineering.md §13); it does not act on the string."""
    torque_on_bit_n_m: float = 0.0
    """The bit's torque in the `drilling` load case (engineering.md §17)."""
    rpm: float = 60.0
    """String rotation (rev/min) in the rotating load cases (engineering.md §17): a usual rotary speed."""
    trip_speed_m_s: float = 0.3
    """Axial speed of tripping, reaming and backreaming (engineering.md §17): about a 27 m stand a minute and a half."""
    top_drive_torque_limit_n_m: float | None = None
    """The top drive's torque rating; None: not given. A load case above it is flagged (engineering.md §17)."""

    def __post_init__(self) -> None:
        if not (self.block_weight_n >= 0 and math.isfinite(self.block_weight_n)):
            raise InputError(f"drilling.block_weight_n must be a finite weight >= 0 N (got {self.block_weight_n:g})")
        if self.initial_state not in INITIAL_STATES:
            raise InputError(f"drilling.initial_state: {self.initial_state!r} is not one of "
                             f"{', '.join(INITIAL_STATES)} (\"sliding\": steady drilling at the ROP, the tools' gain "
                             "at constant surface load; \"static_limit\": the paper's impending slack-off)")
        if not (self.rop_m_s >= 0):
            raise InputError("drilling.rop_m_s must be >= 0 m/s (e.g. 0.001)")
        for name, what in (("torque_on_bit_n_m", "a torque >= 0 N m"), ("rpm", "a rotary speed >= 0 rev/min"),
                           ("trip_speed_m_s", "a speed >= 0 m/s"),
                           ("top_drive_torque_limit_n_m", "a torque > 0 N m")):
            v = getattr(self, name)
            ok = v is None or (math.isfinite(v) and (v > 0 if name == "top_drive_torque_limit_n_m" else v >= 0))
            if not ok:
                raise InputError(f"drilling.{name} must be {what} (got {v:g})")
        if self.bit_bc not in BIT_BCS:
            raise InputError(f"drilling.bit_bc: {self.bit_bc!r} is not one of {', '.join(BIT_BCS)}")
        if not (self.initial_wob_n >= 0):
            raise InputError("drilling.initial_wob_n must be >= 0 N")
        if isinstance(self.top_force_n, str):
            if self.top_force_n != "static":
                raise InputError('drilling.top_force_n must be "static" (the initial state\'s own top force) or a '
                                 'number in N (positive pulls)')
        elif not math.isfinite(self.top_force_n):
            raise InputError("drilling.top_force_n must be finite")


@dataclass(frozen=True)
class Numerics:
    node_spacing_m: float = 5.0
    time_step_s: float = 5e-4
    duration_s: float = 50.0
    output_interval_s: float = 0.01
    settle_s: float = 5.0

    def __post_init__(self) -> None:
        for name in ("node_spacing_m", "time_step_s", "duration_s", "output_interval_s"):
            if not (getattr(self, name) > 0):
                raise InputError(f"numerics.{name} must be > 0 (got {getattr(self, name):g})")
        if not (self.settle_s >= 0):
            raise InputError("numerics.settle_s must be >= 0 s")
        if self.output_interval_s < self.time_step_s:
            raise InputError(
                f"numerics.output_interval_s ({self.output_interval_s:g} s) is shorter than the time step "
                f"({self.time_step_s:g} s); make it a multiple of time_step_s"
            )

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.time_step_s))

    @property
    def output_every(self) -> int:
        """Steps between output samples."""
        return max(1, int(round(self.output_interval_s / self.time_step_s)))


@dataclass(frozen=True)
class Case:
    """Everything one simulation needs. Build from a case file with `wormti.load_case`."""

    well: Well
    string: DrillString = field(default_factory=DrillString)
    fluid: Fluid = field(default_factory=Fluid)
    friction: Friction = field(default_factory=Friction)
    drilling: Drilling = field(default_factory=Drilling)
    tools: Tools = field(default_factory=Tools)
    numerics: Numerics = field(default_factory=Numerics)
    name: str = "case"
    rotation: Rotation = field(default_factory=Rotation)

    def __post_init__(self) -> None:
        self.string.boundaries_m(self.well.td_m)  # raises on lengths that do not fit TD
        self.tools.check_inside(self.well.td_m)
        for i, (_top, _bottom, sec) in enumerate(self.well.hole_bounds_m()):
            mu_s, mu_d = self.hole_friction(sec)
            if mu_d > mu_s:
                raise InputError(f"well.hole[{i}]: dynamic friction {mu_d:g} exceeds static friction {mu_s:g} there; "
                                 "lower friction_dynamic or raise friction_static (a value not given is [friction]'s)")
        self.check_clearance()
        if self.rotation.active and self.friction.law != "stick_slip":
            rot = self.rotation
            raise InputError(f"rotation (top = {rot.top!r}, bit = {rot.bit!r}) needs friction.law = \"stick_slip\": "
                             "the paper's literal law (seed_literal) has no rotation; set the law, or rotation.top = "
                             "\"fixed\" with bit = \"free\"")
        if self.numerics.node_spacing_m > self.well.td_m:
            raise InputError(
                f"numerics.node_spacing_m ({self.numerics.node_spacing_m:g} m) exceeds the string length "
                f"({self.well.td_m:g} m); make it smaller"
            )
        if self.numerics.duration_s <= self.eval_start_s:
            raise InputError(
                f"numerics.duration_s ({self.numerics.duration_s:g} s) leaves no evaluation window: it must exceed "
                f"tools.start_s + numerics.settle_s = {self.eval_start_s:g} s; lengthen it or shorten settle_s"
            )

    def check_clearance(self) -> None:
        """InputError where a string section's OD (its tool joint's, when given) fills a hole section it lies in
        (engineering.md §14: the radial clearance must be > 0)."""
        from .well import HoleSection

        holes = self.well.hole_bounds_m() or [(0.0, self.well.td_m, HoleSection())]
        for i, (top, bottom, sec) in enumerate(self.string.boundaries_m(self.well.td_m)):
            for htop, hbottom, hole in holes:
                if top < hbottom and htop < bottom and sec.clearance_od_m >= hole.diameter_m:
                    raise InputError(f"string.sections[{i}]: its OD {sec.clearance_od_m:g} m fills the hole "
                                     f"(diameter_m {hole.diameter_m:g} m) between {max(top, htop):g} and "
                                     f"{min(bottom, hbottom):g} m MD; give a larger well.hole diameter_m or a smaller "
                                     "od_m / tool_joint_od_m")

    def hole_friction(self, sec) -> tuple[float, float]:
        """(mu_s, mu_d) of hole section `sec`: its own where given, else `[friction]`'s."""
        f = self.friction
        return (f.static if sec.friction_static is None else sec.friction_static,
                f.dynamic if sec.friction_dynamic is None else sec.friction_dynamic)

    def hole_rotating_friction(self, sec) -> float:
        """The friction factor of the rotating load cases in hole section `sec` (engineering.md §17.6): its
        `friction_rotating`, else `friction.rotating`, else its dynamic coefficient."""
        if sec.friction_rotating is not None:
            return sec.friction_rotating
        return self.hole_friction(sec)[1] if self.friction.rotating is None else self.friction.rotating

    @property
    def length_m(self) -> float:
        return self.well.td_m

    @property
    def eval_start_s(self) -> float:
        """Start of the evaluation window: generator start + settle time."""
        return self.tools.start_s + self.numerics.settle_s


class StabilityError(InputError):
    """The time step breaks the CFL limit (Eq 26)."""


def n_elements(case: Case) -> int:
    """Elements of the case's grid: ceil(L / h) (spec §2)."""
    return max(1, math.ceil(case.length_m / case.numerics.node_spacing_m - 1e-9))


def max_stable_time_step_s(case: Case) -> float:
    """Largest tau allowed by Eq 26 on this case's grid: h_eff / max sqrt(E/rho); with rotation (engineering.md
    §18) the torsional wave speed sqrt(G/rho) too (below the axial one for steel, not for any G given)."""
    c = max(s.bar_wave_speed_m_s for s in case.string.sections)
    if case.rotation.active:
        c = max(c, *(s.torsional_wave_speed_m_s for s in case.string.sections))
    return case.length_m / n_elements(case) / c


def check_stability(case: Case) -> None:
    """Refuse an unstable time step, naming the largest allowed."""
    tau_max = max_stable_time_step_s(case)
    tau = case.numerics.time_step_s
    if tau > tau_max * (1 + 1e-12):
        raise StabilityError(
            f"numerics.time_step_s = {tau:g} s is beyond the stability limit c tau / h <= 1 (c the fastest wave "
            "speed, sqrt(E/rho), with rotation also sqrt(G/rho)); "
            f"the largest allowed at node_spacing_m = {case.numerics.node_spacing_m:g} is {tau_max:.4g} s"
        )
