"""What an identification is and reports (issue 21): the options, the result and its JSON (the
issue's "Interface the checks use"). hil.ident.pipeline fills it; hil.ident.refine and
hil.ident.select transform and choose among results."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from hil.ident import diagnostics, steering, structures
from hil.ident.modulating import json_clean
from hil.ident.steering import Trial

DISTURBANCES = ("none", "constant", "slow")


@dataclass(frozen=True)
class Options:
    """How to identify: structure, disturbance (kind and knot spacing, s), modulating-function support
    (s), length L (m) for the speed scaling, output-error refinement, the rudder's sign convention,
    and whether the disturbance has a heading-proportional part (the wind's moment through a zig-zag):
    "on", "off" or "auto" (on where a trial's steady disturbance is significant, HEADING_TERM_DEG)."""
    model: str = "nomoto1"
    disturbance: str = "slow"
    disturbance_s: float = steering.DEFAULT_DISTURBANCE_S
    support_s: float = steering.DEFAULT_SUPPORT_S
    length_m: float = structures.BLUE_LADY_LENGTH_M
    refine: bool = False
    rudder_turns_bow_to_port: bool = True
    heading: str = "auto"

    def knot_spacing_s(self) -> float | None:
        if self.disturbance not in DISTURBANCES:
            raise ValueError(f"disturbance {self.disturbance!r}: use one of {', '.join(DISTURBANCES)}")
        return {"none": None, "constant": math.inf, "slow": self.disturbance_s}[self.disturbance]


@dataclass
class SteeringResult:
    """An identified structure (or a refusal: parameters None) with everything the JSON reports."""
    model: str
    parameters: dict[str, float] | None
    ci95: dict[str, list[float] | None]
    nondimensional: dict[str, Any] | None
    residuals: dict[str, Any]
    verdict: dict[str, str]
    warnings: list[str] = field(default_factory=list)
    method: str = "modulating functions"
    fit_percent: float | None = None
    windows: list[list[float]] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)
    disturbance: dict[str, Any] = field(default_factory=dict)
    details: dict[str, Any] = field(default_factory=dict)
    selection: list[dict[str, Any]] | None = None
    trial_disturbances: list[dict[str, Any]] = field(default_factory=list, repr=False)

    def params_at(self, speed_m_s: float | None, disturbance: dict[str, Any] | None = None) -> dict:
        """Dimensional parameters for a record at speed_m_s (the non-dimensional model rescaled; the
        identified ones when either speed is unknown), with a trial's disturbance terms when given
        ({delta0_deg: number or d(t), psi_gain, psi_ref_deg}), else the mean δ0."""
        assert self.parameters is not None
        params = dict(self.parameters)
        nd = self.nondimensional
        if speed_m_s and nd and nd.get("speed_m_s"):
            params.update(structures.from_nondimensional(self.model, nd, speed_m_s, nd["length_m"]))
        params["delta0_deg"] = self.parameters.get("delta0_deg", 0.0)
        params.update(disturbance or {})
        return params

    def to_json_dict(self) -> dict[str, Any]:
        """The interface keys, and the older flat ones (K, T, …) that `hil tune --from-json` reads."""
        out: dict[str, Any] = {"model": self.model, "parameters": self.parameters, "ci95": self.ci95,
                               "nondimensional": self.nondimensional, "residuals": self.residuals,
                               "validation": [], "verdict": self.verdict, "warnings": self.warnings,
                               "method": self.method, "fit_percent": self.fit_percent,
                               "windows": self.windows, "sources": self.sources,
                               "disturbance": self.disturbance, **self.details}
        if self.selection is not None:
            out["selection"] = self.selection
        if self.parameters:
            for name in ("K", "T", "T1", "T2", "T3", "n3"):
                if name in self.parameters:
                    out[name] = self.parameters[name]
        if self.windows:
            out["window"] = [min(w[0] for w in self.windows), max(w[1] for w in self.windows)]
        return json_clean(out)


def refused(model: str, reason: str, trials: Sequence[Trial], status: str = "refused") -> SteeringResult:
    """A result that carries no parameters, only why."""
    return SteeringResult(model, None, {}, None, diagnostics.residual_summary([]),
                          {"status": status, "reason": reason},
                          windows=[list(tr.window_s) for tr in trials], sources=[tr.source for tr in trials])
