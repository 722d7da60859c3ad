"""A case's initial state by its protocol (engineering.md §11) on its grid, with the contact force per length and
the buckling of its tensions (engineering.md §14): what `wormti statics` shows, in one call."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.case import Case
from .buckling import BucklingLimits, BucklingSummary, buckling_limits, buckling_state, state_names, summarise
from .discretise import Grid, discretise
from .loadcases import hook_load_table
from .rotation import RotatingState, initial_state
from .statics import StaticState

TABLE_ROWS = 12
"""About this many evenly spaced nodes (and the last) make the printed profile."""


@dataclass(frozen=True)
class InitialProfile:
    """The initial state of one case: its grid, the static state, the buckling limits, the state per node (N,)
    (`buckling.STATES` index) and the summary of the tensions against the limits."""

    case: Case
    grid: Grid
    state: StaticState
    limits: BucklingLimits
    states: np.ndarray
    buckling: BucklingSummary
    rotating: tuple[dict, ...] = ()
    """The string turning at `drilling.rpm` at TD (engineering.md §17): the `rotating` (off bottom) and `drilling`
    (on bottom) rows of `loadcases.hook_load_table`, with their surface torque and torsional limits (§17.5)."""
    rotation: RotatingState | None = None
    """The steady rotating slide the dynamics start from (`rotation.top = "constant"` from t = 0 while sliding,
    engineering.md §18); None: the initial state does not turn."""

    @property
    def protocol(self) -> str:
        return self.case.drilling.initial_state

    @property
    def normal_force_n_per_m(self) -> np.ndarray:
        """(N,) N/m: the contact force of each control volume over its length."""
        return self.state.normal_force_n / self.grid.cell_m

    def table_nodes(self) -> list[int]:
        """The node indices of the printed profile: about TABLE_ROWS evenly spaced, the last always."""
        n = self.grid.n_nodes
        return sorted(set(list(range(0, n, max(1, n // TABLE_ROWS))) + [n - 1]))

    def to_json(self) -> dict:
        """The profile in SI as plain numbers and lists (the `--json` object)."""
        st, lim = self.state, self.limits
        return {
            "initial_state": self.protocol, "hook_load_n": st.hook_load_n, "top_displacement_m": st.top_displacement_m,
            "md_m": self.grid.s_m, "tension_n": st.node_tension_n, "normal_force_n_per_m": self.normal_force_n_per_m,
            "sinusoidal_critical_n": lim.sinusoidal_critical_n, "helical_critical_n": lim.helical_critical_n,
            "buckling_state": state_names(self.states), "yield_force_n": lim.yield_force_n,
            "buckling": self.buckling.row(), "rotating": list(self.rotating),
            "initial_surface_torque_n_m": None if self.rotation is None else self.rotation.surface_torque_n_m,
        }


def initial_profile(case: Case) -> InitialProfile:
    """The case's initial state, as its dynamics start from it (`rotation.initial_state`), on its grid with its
    buckling: the state of each node and the summary from the initial node tensions."""
    grid = discretise(case)
    st, rot = initial_state(case, grid)
    lim = buckling_limits(case, grid)
    states = buckling_state(st.node_tension_n, lim)
    return InitialProfile(case=case, grid=grid, state=st, limits=lim, states=states,
                          buckling=summarise(st.node_tension_n, lim, states=states),
                          rotating=tuple(hook_load_table(case, ROTATING_STATES).rows()), rotation=rot)


ROTATING_STATES = ("rotating", "drilling")
"""The turning T&D rows `statics` reports beside the initial state (which turns only in the steady rotating slide)."""
