"""wormti: friction-reduction vibration drilling (earthworm-like arrangement), batched on Taichi.

Data flow, one folder per step: a case is described (`model`), discretised (`numerics`), advanced
(`engine`), stored (`io`), and used (`studies`, `placement`, `analysis`, `viz`). `simulate` runs cases
end to end. The paper's reproduction is the separate package `wormti_paper`.
"""

from ._version import __version__
from .errors import EngineError, FileError, InputError, WormtiError
from .io.results import Results, open_results, write_results
from .model.case import Case, Drilling, Fluid, Friction, Numerics, max_stable_time_step_s
from .model.casefile import CaseError, case_hash, load_case, resolved_toml
from .model.drillstring import DrillString, Section
from .model.tools import Tools
from .model.well import Well
from .numerics.discretise import discretise
from .numerics.statics import solve_statics
from .simulate import simulate

__all__ = [
    "Case", "CaseError", "DrillString", "Drilling", "EngineError", "FileError", "Fluid", "Friction", "InputError",
    "Numerics", "Results", "Section", "Tools", "Well", "WormtiError", "case_hash", "discretise", "load_case",
    "max_stable_time_step_s", "open_results", "resolved_toml", "simulate", "solve_statics", "write_results",
    "__version__",
]
