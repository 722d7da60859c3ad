"""The batches the engine tests share (a plain module, so tests/test_gpu.py's subprocess can import it too): the
cross-check's one-instance-per-feature batch, and the mixed-node-count batches.

Every batch here has <= 8 instances, <= 256 nodes and <= 4 shakers (the mixed batches: <= 32 instance slots,
<= 1024 nodes, <= 8 shakers), so one compiled engine serves them all (the kernel compiles once per friction law).
"""

from __future__ import annotations

from wormti.model.casefile import load_case
from wormti.numerics.batch import build_batch

BASE = ('drilling.initial_state="static_limit"', "drilling.initial_wob_n=0",  # the paper's start unless set
        "well.td_m=1000", "numerics.duration_s=1.0", "numerics.settle_s=0.2", "tools.start_s=0.1",
        "numerics.output_interval_s=0.0015")  # every 3 steps: 667 samples, 3 engine chunks, a partial last one
# one instance per feature; all share N = 201 nodes, tau, duration and output interval
VARIANTS = {
    "earthworm": ("tools.shaker_positions_m=[250.0, 500.0, 750.0]",),
    "multi_lowfric_60hz": ("tools.arrangement='multi'", "tools.shaker_positions_m=[300.0, 610.3, 880.0]",
                           "friction.static=0.2", "friction.dynamic=0.15", "tools.frequency_hz=60"),
    "single_dirichlet": ("tools.arrangement='single'", "tools.shaker_positions_m=[707.7]",
                         "tools.pressure_amplitude_pa=1e6", "drilling.bit_bc='dirichlet'", "drilling.rop_m_s=0.01"),
    "build_offset_wob0": ("well.profile='build'", "well.kickoff_m=200", "tools.pulse_shape='offset_25_75'",
                          "tools.shaker_positions_m=[400.0, 702.5, 997.5]", "drilling.initial_wob_n=2e4"),
    "build_seed_halfsine_push": ("well.profile='build'", "well.kickoff_m=100", "friction.normal_force_sign='seed'",
                                 "tools.pulse_shape='positive_half'", "tools.shaker_positions_m=[600.0, 900.0]",
                                 "drilling.top_force_n=-1e5", "fluid.drag_n_s_m2=20"),
    "no_tools_push": ("tools.arrangement='none'", "tools.shaker_positions_m=[]", "drilling.top_force_n=-3e5"),
    # a later generator and a longer settle: instances enter the on / evaluation windows at different steps;
    # a shaker on the top node, two sharing a node (centres exactly one shaker length apart)
    "late_start_earthworm": ("tools.shaker_positions_m=[2.5, 500.0, 505.0]", "tools.start_s=0.3",
                             "numerics.settle_s=0.35", "tools.frequency_hz=11", "drilling.rop_m_s=0.002"),
    # the sliding start (engineering.md §11): every node moving at the ROP from t = 0, curved and straight hole
    "sliding_build_wob0": ("drilling.initial_state='sliding'", "drilling.initial_wob_n=2e4", "well.profile='build'",
                           "well.kickoff_m=200", "tools.shaker_positions_m=[400.0, 702.5, 997.5]"),
    "sliding_dirichlet_single": ("drilling.initial_state='sliding'", "drilling.bit_bc='dirichlet'",
                                 "tools.arrangement='single'", "tools.shaker_positions_m=[807.7]"),
    # helical contact (engineering.md §14) with the tools on: 220 kN on the bit of a build-and-hold string, the
    # compression near the horizontal part's F_h (~223 kN), so nodes go in and out of helical buckling; its group
    # runs every node through the general body, the other lanes of that group included (batch invariance)
    "helical_build_tools": ("drilling.initial_state='sliding'", "drilling.initial_wob_n=2.2e5", "well.profile='build'",
                            "well.kickoff_m=200", "well.build_rate_deg_per_30m=6",
                            "tools.shaker_positions_m=[400.0, 702.5, 997.5]", "friction.buckling_contact='helical'"),
}
LAWS = ("stick_slip", "seed_literal")

# Each (law, accumulator phase) pair is a separately compiled kernel variant (~20-30 s cold on 2 cores).
# stick_slip covers all four phases (off, on, eval, mixed windows); seed_literal runs with one shared window
# (settle 0: off and eval only), the window code being law-independent.
LAW_SETS = {"stick_slip": (), "seed_literal": ("tools.start_s=0.1", "numerics.settle_s=0")}


def batch_for(law):
    """(the cross-check's batch under `law`, its cases): one instance per entry of VARIANTS."""
    cases = [load_case(None, [*BASE, *v, f"friction.law='{law}'", *LAW_SETS[law]])[0] for v in VARIANTS.values()]
    return build_batch(cases), cases


# ----------------------------------------------------------------------------- batches of different node counts

MIXED_BASE = ('drilling.initial_state="static_limit"', "drilling.initial_wob_n=0", "numerics.duration_s=0.6",
              "numerics.settle_s=0.2", "tools.start_s=0.1", "numerics.output_interval_s=0.0015")
# per depth: straight earthworm, a build (curved hole) with a pulse offset, helical contact in a build, tools off
FEATURES = {
    "earthworm": lambda td: (f"tools.shaker_positions_m=[{0.25 * td}, {0.75 * td}]",),
    "build": lambda td: ("well.profile='build'", "well.kickoff_m=200", "tools.pulse_shape='offset_25_75'",
                         f"tools.shaker_positions_m=[{0.4 * td}, {td - 2.5}]", "drilling.initial_wob_n=2e4"),
    "helical": lambda td: ("drilling.initial_state='sliding'", "drilling.initial_wob_n=2.2e5", "well.profile='build'",
                           "well.kickoff_m=200", "well.build_rate_deg_per_30m=6",
                           f"tools.shaker_positions_m=[{0.5 * td}]", "friction.buckling_contact='helical'"),
    "no_tools": lambda td: ("tools.arrangement='none'", "tools.shaker_positions_m=[]", "drilling.top_force_n=-2e5"),
}


def cases_at(td, names, law="stick_slip"):
    """The FEATURES `names` on a well of measured depth `td` (m), under `law`."""
    return [load_case(None, [*MIXED_BASE, f"well.td_m={td}", *FEATURES[n](td), f"friction.law='{law}'"])[0]
            for n in names]


def mixed_batches(law):
    """Three node counts: 201, 202 (one more) and 121 (many fewer); 3, 1 and 5 instances (dummy lanes in the
    groups of 3 and 5, a batch of one)."""
    specs = [(1000, ("earthworm", "build", "helical")), (1005, ("build",)),
             (600, ("no_tools", "earthworm", "build", "helical", "earthworm"))]
    if law == "seed_literal":
        specs = [(1000, ("earthworm", "build")), (600, ("build", "no_tools", "earthworm"))]
    return [build_batch(cases_at(td, names, law)) for td, names in specs]


# ----------------------------------------------------------------------------- a turning batch (engineering.md §18)

ROT_BASE = ('drilling.initial_state="static_limit"', "drilling.initial_wob_n=0", "well.td_m=800",
            "numerics.node_spacing_m=10", "numerics.time_step_s=1e-3", "numerics.duration_s=1.2",
            "numerics.settle_s=0.3", "tools.start_s=0.1", "numerics.output_interval_s=1e-3")
"""81 nodes, 1200 steps, a sample every step: 1200 samples, 5 engine chunks (256 samples each, a partial last one);
the tools start (step 100) and the window opens (step 300, 450 for one instance) inside a chunk."""
_SLIDE = ('drilling.initial_state="sliding"', "drilling.initial_wob_n=2e4")
_BUILD = ('well.profile="build"', "well.kickoff_m=200", "well.build_rate_deg_per_30m=6")
_TOOLS = ("tools.shaker_positions_m=[300.0, 550.0]",)
_OFF = ("tools.arrangement='none'", "tools.shaker_positions_m=[]")
_ROCK = ('rotation.top="rocking"', "rotation.rocking_amplitude_deg=90", "rotation.rocking_period_s=0.5")
ROT_HOLES = [{"bottom_md_m": 400.0, "diameter_m": 0.2445, "cased": True, "friction_dynamic": 0.15,
              "friction_static": 0.2}, {"diameter_m": 0.2159}]
"""`[[well.hole]]` of the per-hole friction instance: cased to 400 m with its own friction, then open hole."""
ROT_VARIANTS = {
    # the top held, the bit free: the axial model (engineering.md §18.3), stick-slip under the tools
    "fixed": (*_BUILD, *_SLIDE, *_TOOLS),
    # the steady rotating slide (§18.5): constant from t = 0 in the sliding start, tools off
    "steady": (*_BUILD, *_SLIDE, *_OFF, 'rotation.top="constant"', "drilling.rpm=60"),
    # constant with a later start and a ramp, from the static limit (nodes stuck at first)
    "ramped": (*_BUILD, *_TOOLS, 'rotation.top="constant"', "drilling.rpm=30", "rotation.ramp_s=0.3",
               "rotation.start_s=0.2"),
    "rocking_tools": (*_SLIDE, *_TOOLS, *_ROCK),
    # rocking a rotating bit in the build, its window later (the steps before it run masked per lane: M_MIXED)
    "rocking_rotating_build": (*_BUILD, *_SLIDE, *_TOOLS, 'rotation.top="rocking"', 'rotation.bit="rotating"',
                               "rotation.rocking_amplitude_deg=120", "rotation.rocking_period_s=0.4",
                               "numerics.settle_s=0.45"),
    "motor_fixed_top": (*_BUILD, *_SLIDE, *_TOOLS, 'rotation.bit="motor"'),
    # helical contact (engineering.md §14): 220 kN on the bit, nodes in and out of helical buckling
    "helical_rocking": (*_BUILD, *_SLIDE, *_TOOLS, "drilling.initial_wob_n=2.2e5",
                        "friction.buckling_contact='helical'", 'rotation.top="rocking"',
                        "rotation.rocking_amplitude_deg=60", "rotation.rocking_period_s=0.3"),
    "dirichlet_constant": (*_SLIDE, *_TOOLS, 'drilling.bit_bc="dirichlet"', "drilling.rop_m_s=0.01",
                           'rotation.top="constant"', "drilling.rpm=40", "rotation.start_s=0.05"),
    "holes_rocking": (*_BUILD, *_SLIDE, *_TOOLS, *_ROCK),  # with ROT_HOLES
}


def rotation_case(name: str, *sets: str):
    """The ROT_VARIANTS case `name` (on ROT_BASE, then `sets`); "holes_rocking" with its `[[well.hole]]`."""
    from wormti.model.casefile import apply_overrides, build_case, default_raw, resolve

    raw = apply_overrides(default_raw(), [*ROT_BASE, *ROT_VARIANTS[name], *sets])
    if name == "holes_rocking":
        raw["well"]["hole"] = [dict(h) for h in ROT_HOLES]
    return build_case(resolve(raw))


def rotation_batch(*sets: str):
    """(the turning batch, its cases): one instance per entry of ROT_VARIANTS, 81 nodes each."""
    cases = [rotation_case(n, *sets) for n in ROT_VARIANTS]
    return build_batch(cases), cases
