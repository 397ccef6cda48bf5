"""Offline identification of Nomoto steering models by the modulating-function method.

- functions: modulating functions (typed expressions in t, parsed safely; built-in families)
- modulating: the method for eq. (1) of Wysocki (any n, m), J_f, conditioning, refusals
- nomoto: first/second-order Nomoto from r or ψ, bias, stacking, intervals, fit
- sources: CSV and MCAP records, manoeuvre windows

The names below are looked up in their modules when first asked for (PEP 562), so that importing
one module of the package (``hil.ident.sources`` for `hil identify`'s records) does not import them
all: the issue-5 estimator (``nomoto``) alone brings scipy.signal and with it scipy.stats.
"""
import importlib

_EXPORTS = {"IdentificationError": "modulating", "ModulatingFunctionError": "functions",
            "NomotoResult": "nomoto", "Segment": "nomoto", "identify": "nomoto",
            "identify_record": "nomoto", "SourceError": "sources", "SteeringLog": "sources",
            "find_manoeuvre_windows": "sources", "read_record": "sources"}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:  # a submodule (`from hil.ident import structures`) is imported as usual
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
