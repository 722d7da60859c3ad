"""wormti: friction-reduction vibration drilling (earthworm-like arrangement), batched on Taichi.

Data flow: case file -> Case -> discretise/statics -> Batch -> engine (Taichi or NumPy reference)
-> Results -> HDF5 / analysis / plots.
"""

from .case import Case, Drilling, Fluid, Friction, Numerics
from .casefile import CaseError, case_hash, load_case, resolved_toml
from .discretise import discretise, max_stable_time_step_s
from .drillstring import DrillString, Section
from .results import Results, open_results, write_results
from .simulate import simulate
from .statics import solve_statics
from .tools import Tools
from .well import Well

__version__ = "0.1.0"

__all__ = [
    "Case", "CaseError", "DrillString", "Drilling", "Fluid", "Friction", "Numerics", "Results", "Section",
    "Tools", "Well", "case_hash", "discretise", "load_case", "max_stable_time_step_s", "open_results",
    "resolved_toml", "simulate", "solve_statics", "write_results", "__version__",
]
