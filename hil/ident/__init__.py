"""Offline identification of Nomoto steering models by the modulating-function method.

- functions: modulating functions (typed expressions in t, parsed safely; built-in families)
- modulating: the method for eq. (1) of Wysocki (any n, m), J_f, conditioning, refusals
- nomoto: first/second-order Nomoto from r or ψ, bias, stacking, intervals, fit
- sources: CSV and MCAP records, manoeuvre windows
"""
from hil.ident.functions import ModulatingFunctionError
from hil.ident.modulating import IdentificationError
from hil.ident.nomoto import NomotoResult, Segment, identify, identify_record
from hil.ident.sources import SourceError, SteeringLog, find_manoeuvre_windows, read_record

__all__ = ["IdentificationError", "ModulatingFunctionError", "NomotoResult", "Segment", "SourceError",
           "SteeringLog", "find_manoeuvre_windows", "identify", "identify_record", "read_record"]
