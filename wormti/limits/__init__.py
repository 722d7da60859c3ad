"""Limits of a sliding string (engineering.md §14): lockup and reach, without and with the tools, and their odds
under friction uncertainty. Beside `studies` and `placement`: built on numerics (statics, load cases, buckling)
and the simulation runner. The rotating reach (engineering.md §14.6) beside it: `rotating`.

Rooms: `depth` (the case at a bit depth), `march` (the sliding march of many cases at once), `search` (the
request and the searches without and with tools), `draws` (the friction draws), `reach` (the result and its
summary, `reach` and `plan_text`), `rotating` (the rotating reach), `turning` (a case's rotation in the dynamics
as the reach and the optimiser state it). The search itself is
`wormti.limits.reach.reach`: exported here it would hide its module (`wormti.limits.reach`) from attribute lookups
such as `mock.patch`."""

from .depth import case_at_depth, grids_at, with_friction
from .draws import Draws, draws_of, friction_draws, monte_carlo_cases, read_monte_carlo
from .march import Stacked, march_locked, sliding_hook_load_n
from .reach import LIMITED_BY, ReachResult, plan_text
from .rotating import ROTATING_LIMITED_BY, rotating_margins, rotating_reach
from .search import ReachRequest, dynamic_reach, quasi_static_reach, scan_depths, scan_rows
from .turning import rotation_json, rotation_text

__all__ = ["LIMITED_BY", "ROTATING_LIMITED_BY", "Draws", "ReachRequest", "ReachResult", "Stacked", "case_at_depth",
           "draws_of", "dynamic_reach", "friction_draws", "grids_at", "march_locked", "monte_carlo_cases",
           "plan_text", "quasi_static_reach", "read_monte_carlo", "rotating_margins", "rotating_reach",
           "rotation_json", "rotation_text", "scan_depths", "scan_rows", "sliding_hook_load_n", "with_friction"]
