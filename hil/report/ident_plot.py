"""The figure of an identification (`hil identify --plot`): the measured output against the
identified Nomoto model's, window by window, and the rudder below. PNG.

hil.report and hil.ident are rooms of one floor and import neither each other, so the caller hands
over the model's responses (hil.ident.nomoto.model_response) with the result they came from.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def write_response_plot(result: Any, segments: Sequence[Any], model_outputs: Sequence[np.ndarray],
                        path: Path) -> Path:
    """PNG at path of each segment's measured output (r in deg/s or ψ in deg) with the model's
    (model_outputs, one array per segment), and the rudder δ (deg) against t (s).

    result is a hil.ident.NomotoResult (model, output, K, T, T1–T3, fit_percent); segments are its
    hil.ident.Segment windows (t_s, delta_deg, output)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    label = "r (deg/s)" if result.output == "r" else "ψ (deg)"
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    for n, (seg, model_output) in enumerate(zip(segments, model_outputs)):
        first = n == 0
        top.plot(seg.t_s, seg.output, color="0.4", lw=0.8, label="measured" if first else None)
        top.plot(seg.t_s, model_output, color="C1", lw=1.2,
                 label=f"{result.model}: fit {result.fit_percent:.1f} %" if first else None)
        bottom.plot(seg.t_s, seg.delta_deg, color="C0", lw=0.9)
    top.set_ylabel(label)
    top.set_title(f"K = {result.K:.5g} 1/s, T = {result.T:.4g} s"
                  + (f" (T1 {result.T1:.4g}, T2 {result.T2:.4g}, T3 {result.T3:.4g} s)"
                     if result.model == "nomoto2" else ""))
    top.legend()
    bottom.set_ylabel("rudder δ (deg)")
    bottom.set_xlabel("t (s)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_validation_plot(model: str, entries: Sequence[dict], curves: Sequence[dict], path: Path) -> Path:
    """PNG at path: for each validation record (one panel each) the measured heading ψ (deg)
    against the model's free run and, with a horizon, the end points of its S-seconds-ahead
    predictions, against t (s) of that record.

    entries are the JSON's validation entries (source, fit_percent, horizon_s,
    free_run_fit_percent); curves the arrays hil.ident.validation.validate returned beside each
    (t_s, psi_deg, free_run_psi_deg[, horizon_t_s, horizon_psi_deg])."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(entries), 1, squeeze=False, figsize=(9, 3.2 * len(entries)))
    for ax, entry, curve in zip(axes[:, 0], entries, curves):
        ax.plot(curve["t_s"], curve["psi_deg"], color="0.3", lw=0.9, label="measured")
        ax.plot(curve["t_s"], curve["free_run_psi_deg"], color="C1", lw=1.0,
                label=f"{model} free run: fit {_percent(entry['free_run_fit_percent'])}")
        if entry.get("horizon_s") is not None:
            ax.plot(curve["horizon_t_s"], curve["horizon_psi_deg"], color="C2", lw=1.0,
                    label=f"{entry['horizon_s']:g} s ahead: fit {_percent(entry['fit_percent'])}")
        ax.set_title(Path(entry["source"]).name, fontsize=9)
        ax.set_ylabel("ψ (deg)")
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.1f} %"
