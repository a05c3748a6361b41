"""Vehicle parameters: definitions (data/params.toml), the store over the configuration, the MAVLink
parameter protocol."""
from .definitions import ParamDef, load_definitions
from .service import ParamService
from .store import ParamFileError, ParamStore, SetResult

__all__ = ["ParamDef", "load_definitions", "ParamService", "ParamStore", "ParamFileError", "SetResult"]
