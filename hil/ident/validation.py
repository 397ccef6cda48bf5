"""Validation of an identified steering model on other records, as MATLAB's ``compare`` does
(issue 21, part 5). The model is taken from the numbers of its JSON alone (``model_from_json``) and
simulated through the equations of hil.ident.structures, so what is reported is what anyone holding
the JSON can recompute (``recompute_fit``).

Fit (``compare``'s NRMSE): fit = 100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖) % on the heading ψ (deg), ȳ the mean of
the measured y that enter the fit.

- Free run (``--validate`` without ``--horizon``): the model simulated on the record's measured
  rudder over the window [t0, t1], from the measured heading and rate of turn at t0 (for nomoto2
  r'(t0) = the slope at t0 of a least-squares quadratic through r over the first RATE_FIT_S).
  The disturbance is the JSON's constant delta0_deg. y and ŷ are every sample of the window.
- S-seconds-ahead prediction (``--horizon S``, ``compare(data, model, S)``): a prediction starts at
  every sample t_s of the window that has DISTURBANCE_WINDOW_S of data before it and S after it.
  Each starts from the measured ψ(t_s) and r(t_s), taken as the values at t_s of least-squares
  lines through the last RATE_FIT_S of ψ and of r (causal, and without a mean's lag on a trend;
  a single sample carries the gyro's noise and the waves' 3 s yaw, and each 0.1 deg/s of r0 is
  T × 0.1 deg at the end: on silm-lake trials lines through 10 s raised the 30 s fit from 76 to
  88 %; on a noise-free record they cost a few points, as they cut the bend of r after a switch);
  for nomoto2 r'(t_s) is the slope at t_s of a quadratic through the last RATE_FIT_S of r. It
  runs S seconds on the measured rudder. Its disturbance is re-estimated from the data before
  its start: δ0 is the rudder-equivalent bias that makes the model's equation hold on average
  over [t_s − W, t_s] (W = DISTURBANCE_WINDOW_S); averaging T r' + r + n3 r³ = K (δ − δ0) over
  the stretch gives
      δ0 = mean(δ) − [T (r̄_end − r̄_begin)/W + mean(r) + n3 mean(r³)] / K
  (nomoto2: T1 T2 (ṙ_end − ṙ_begin)/W + (T1+T2) (r̄_end − r̄_begin)/W + mean(r)
  = K (mean(δ) − δ0 + T3 (δ_end − δ_begin)/W)), r̄ at each end the value of the line through
  RATE_FIT_S of r there, ṙ the slope of a quadratic through it. W = 60 s (30 s gave 1–3 points
  less on silm-lake trials). This carries the slowly varying disturbance (the wind's yaw moment
  changes with the heading) into each prediction from the data before it, as ``compare``'s
  predictor carries its noise model.
  y and ŷ are the predictions' END POINTS: y(t_s + S) against ŷ(t_s + S | data up to t_s), one
  pair per start — ``compare``'s k-step-ahead fit. ``free_run_fit_percent`` is reported beside it.

Speed: a model whose JSON has ``nondimensional`` (K_prime, T_prime, ...) and ``length_m`` is
rescaled to the validation record's measured mean speed over the window (structures.
from_nondimensional) when the record has a speed; otherwise the JSON's dimensional parameters are
used as they are.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.ident import structures
from hil.ident.modulating import IdentificationError

DISTURBANCE_WINDOW_S = 60.0   # W: the stretch before a prediction that sets its δ0
RATE_FIT_S = 10.0             # r at a start and at each end of W: a line fitted over this before it
START_FIT_DEGREE = 1          # lines (2, quadratics, lost 2-6 points on silm-lake: more noise)


@dataclass(frozen=True)
class ValidationModel:
    """A steering model as its JSON gives it: structure, dimensional parameters (structures'
    names) and, if the JSON has them, the non-dimensional ones and the length (m)."""
    model: str
    parameters: dict[str, float]
    nondimensional: dict[str, float] | None = None
    length_m: float | None = None

    def at_speed(self, speed_m_s: float | None) -> dict[str, float]:
        """The dimensional parameters at a record's speed (m/s): rescaled if non-dimensional."""
        if self.nondimensional is None or self.length_m is None or not speed_m_s or speed_m_s <= 0:
            return dict(self.parameters)
        return structures.from_nondimensional(self.model, self.nondimensional, speed_m_s, self.length_m)


def model_from_json(result: Mapping[str, Any]) -> ValidationModel:
    """The model of a `hil identify --json` object: ``parameters`` (or, in the older form, K, T,
    T1–T3, bias_deg at the top level) and ``nondimensional``. IdentificationError when a parameter
    the structure needs is missing or not a finite number."""
    model = result.get("model")
    if model not in structures.MODELS:
        raise IdentificationError(f"model {model!r}: the JSON names no structure of "
                                  f"{', '.join(structures.MODELS)}")
    source = result.get("parameters") if isinstance(result.get("parameters"), Mapping) else result
    params = {}
    for name in structures.parameter_names(model):
        value = source.get(name)
        if name == "delta0_deg" and value is None:
            value = source.get("bias_deg", 0.0) or 0.0
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            raise IdentificationError(f"the JSON's {model} model needs a number {name!r}, got {value!r}")
        params[name] = float(value)
    return ValidationModel(model, params, *_nondimensional(result, model, params))


def _nondimensional(result: Mapping[str, Any], model: str, params: dict[str, float]
                    ) -> tuple[dict[str, float] | None, float | None]:
    nd = result.get("nondimensional")
    if not isinstance(nd, Mapping):
        return None, None
    length = nd.get("length_m")
    needed = [n for n in structures.to_nondimensional(model, params, 1.0, 1.0) if n != "delta0_deg"]
    values = {n: nd.get(n) for n in needed}
    if not isinstance(length, (int, float)) or not length > 0 or not all(
            isinstance(v, (int, float)) and math.isfinite(v) for v in values.values()):
        return None, None
    values["delta0_deg"] = params.get("delta0_deg", 0.0)
    return {k: float(v) for k, v in values.items()}, float(length)


def nrmse_fit_percent(y: np.ndarray, y_hat: np.ndarray) -> float:
    """compare's fit, 100 (1 − ‖y − ŷ‖/‖y − ȳ‖) %; NaN when y does not vary."""
    y, y_hat = np.asarray(y, dtype=float), np.asarray(y_hat, dtype=float)
    spread = float(np.linalg.norm(y - np.mean(y)))
    if spread == 0.0 or not np.all(np.isfinite(y_hat)):
        return math.nan  # (a model that diverged on the record: reported as null)
    return 100.0 * (1.0 - float(np.linalg.norm(y - y_hat)) / spread)


@dataclass(frozen=True)
class ValidationRecord:
    """The part of a record a validation uses: t (s), rudder δ (deg), heading ψ (deg, unwrapped),
    rate of turn r (deg/s) and the mean speed (m/s, or None)."""
    t_s: np.ndarray
    delta_deg: np.ndarray
    psi_deg: np.ndarray
    r_deg_s: np.ndarray
    speed_m_s: float | None
    source: str


def validation_record(record: Any, window_s: tuple[float, float] | None = None) -> ValidationRecord:
    """A hil.ident.SteeringLog cut to window_s (default: the whole record). Without a measured
    rate of turn, r is the heading's central difference (deg/s)."""
    t = np.asarray(record.t_s, dtype=float)
    if record.psi_deg is None:
        raise IdentificationError(f"{record.source}: has no heading psi_deg; validation fits the heading")
    lo, hi = (t[0], t[-1]) if window_s is None else window_s
    if lo < t[0] - 1e-9 or hi > t[-1] + 1e-9 or not hi > lo:
        raise IdentificationError(f"{record.source}: validation window [{lo:g}, {hi:g}] s is outside "
                                  f"the record [{t[0]:g}, {t[-1]:g}] s")
    inside = (t >= lo - 1e-9) & (t <= hi + 1e-9)
    if inside.sum() < 8:
        raise IdentificationError(f"{record.source}: fewer than 8 samples in [{lo:g}, {hi:g}] s")
    psi = np.asarray(record.psi_deg, dtype=float)
    r = record.r_deg_s if record.r_deg_s is not None else np.gradient(psi, t)
    speed = None
    u = getattr(record, "u_m_s", None)
    if u is not None:
        speed = float(np.mean(np.asarray(u, dtype=float)[inside]))
    return ValidationRecord(t[inside], np.asarray(record.delta_deg, dtype=float)[inside], psi[inside],
                            np.asarray(r, dtype=float)[inside], speed, str(record.source))


def _rate_slope(t_s: np.ndarray, r_deg_s: np.ndarray) -> float:
    """r'(t0) (deg/s²): the slope at the first sample of a least-squares quadratic through r (a
    line's slope is the mean over the stretch, late where the rudder is moving; an error e in
    r'(t0) moves a nomoto2 heading by about e T1 T2 for good)."""
    if t_s.size < 3 or np.ptp(t_s) == 0.0:
        return 0.0 if t_s.size < 2 else float((r_deg_s[1] - r_deg_s[0]) / (t_s[1] - t_s[0]))
    return float(np.polyfit(t_s - t_s[0], r_deg_s, 2)[1])


def free_run(model: str, params: Mapping[str, float], t_s: np.ndarray, delta_deg: np.ndarray,
             psi0_deg: float, r0_deg_s: float, r_dot0_deg_s2: float = 0.0) -> np.ndarray:
    """ψ (deg) of the model simulated on the sampled rudder from (ψ0, r0[, r'0]) at t_s[0].

    structures.rhs integrated by LSODA (scipy odeint, relative and absolute tolerance 1e-8) on the
    rudder's linear interpolant, at the record's samples: the same equations as
    structures.simulate, at a twentieth of its cost on a long record (it steps over the stretches
    where the rudder holds)."""
    from scipy.integrate import odeint

    t = np.asarray(t_s, dtype=float)
    u = np.asarray(delta_deg, dtype=float)
    slopes = np.append(np.diff(u) / np.diff(t), 0.0)
    last = len(t) - 1

    def derivative(state: np.ndarray, time_s: float) -> np.ndarray:
        j = min(max(int(np.searchsorted(t, time_s, side="right")) - 1, 0), last)
        delta = u[j] + slopes[j] * (time_s - t[j])
        return structures.rhs(model, state, delta, params, time_s, slopes[j])

    state0 = np.array([psi0_deg, r0_deg_s, r_dot0_deg_s2][:structures.state_size(model)])
    states = odeint(derivative, state0, t, rtol=1e-8, atol=1e-8, hmax=max(t[-1] - t[0], 1.0),
                    tcrit=t[np.flatnonzero(np.abs(np.diff(slopes)) > 0)])
    return states[:, 0]


def _window_means(values: np.ndarray, ends: np.ndarray, width: int) -> np.ndarray:
    """Mean of values[e − width + 1 … e] for each index e in ends (cumulative sums)."""
    sums = np.concatenate([[0.0], np.cumsum(values)])
    return (sums[ends + 1] - sums[ends + 1 - width]) / width


def trailing_line_end(values: np.ndarray, ends: np.ndarray, width: int,
                      degree: int = 1, slope: bool = False) -> np.ndarray:
    """For each index e in ends, the value at e of the least-squares polynomial (degree 1: a
    line) through values[e − width + 1 … e] (uniform samples): a causal estimate that follows a
    trend (and, degree 2, a bend) without the lag of a mean; slope: its derivative at e instead,
    per sample (divide by the step). Cumulative sums of o^p · y with the offset o = k − e from
    the end, so every window costs the same few operations. width > degree."""
    k = np.arange(values.size, dtype=float)
    e = ends.astype(float)
    raw = []  # Σ k^p y over each window, p = 0 … degree
    for p in range(degree + 1):
        sums = np.concatenate([[0.0], np.cumsum(k ** p * values)])
        raw.append(sums[ends + 1] - sums[ends + 1 - width])
    # Σ (k − e)^q y = Σ_p C(q, p) (−e)^(q−p) Σ k^p y
    from math import comb
    moments = np.array([sum(comb(q, p) * (-e) ** (q - p) * raw[p] for p in range(q + 1))
                        for q in range(degree + 1)])
    offsets = np.arange(width, dtype=float) - (width - 1)
    design = np.vander(offsets, degree + 1, increasing=True)
    row = np.linalg.inv(design.T @ design)[1 if slope else 0]
    return row @ moments


def local_bias_deg(model: str, params: Mapping[str, float], rec: ValidationRecord,
                   starts: np.ndarray, window: int, end_mean: int, dt_s: float) -> np.ndarray:
    """δ0 (deg) at each start index from the stretch of ``window`` samples before it (module
    docstring), vectorized over the starts."""
    begins = starts - window + 1
    span_s = (window - 1) * dt_s
    r_end = trailing_line_end(rec.r_deg_s, starts, end_mean, START_FIT_DEGREE)
    r_begin = trailing_line_end(rec.r_deg_s, begins + end_mean - 1, end_mean, START_FIT_DEGREE)
    mean_r = _window_means(rec.r_deg_s, starts, window)
    mean_delta = _window_means(rec.delta_deg, starts, window)
    k = params["K"]
    if model == "nomoto2":
        t1, t2, t3 = params["T1"], params["T2"], params["T3"]
        width = max(3, end_mean)
        rdot_end = trailing_line_end(rec.r_deg_s, starts, width, 2, slope=True) / dt_s
        rdot_begin = trailing_line_end(rec.r_deg_s, begins + width - 1, width, 2, slope=True) / dt_s
        left = t1 * t2 * (rdot_end - rdot_begin) / span_s + (t1 + t2) * (r_end - r_begin) / span_s + mean_r
        delta_rate = (rec.delta_deg[starts] - rec.delta_deg[begins]) / span_s
        return mean_delta + t3 * delta_rate - left / k
    left = params["T"] * (r_end - r_begin) / span_s + mean_r
    if model == "norrbin":
        left = left + params["n3"] * _window_means(rec.r_deg_s * rec.r_deg_s * rec.r_deg_s, starts, window)
    return mean_delta - left / k


def horizon_predictions(model: str, params: Mapping[str, float], rec: ValidationRecord,
                        horizon_s: float, rate_fit_s: float = RATE_FIT_S) -> tuple[np.ndarray, np.ndarray]:
    """(end indices, predicted ψ at them) of the horizon_s-ahead predictions (module docstring):
    every start with DISTURBANCE_WINDOW_S before it and horizon_s after it, all advanced together
    by classical RK4 on the sample intervals (structures.rhs on arrays, one column per start)."""
    t = rec.t_s
    dt = float(np.median(np.diff(t)))
    window = int(round(DISTURBANCE_WINDOW_S / dt)) + 1
    end_mean = max(2, int(round(rate_fit_s / dt)))
    ahead = int(round(horizon_s / dt))
    if ahead < 1:
        raise IdentificationError(f"--horizon {horizon_s:g} s is shorter than a sample ({dt:g} s)")
    starts = np.arange(window - 1, len(t) - ahead)
    if starts.size < 2:
        raise IdentificationError(
            f"{rec.source}: {t[-1] - t[0]:.0f} s is too short for {horizon_s:g} s predictions "
            f"after {DISTURBANCE_WINDOW_S:g} s of disturbance estimate")
    bias = local_bias_deg(model, params, rec, starts, window, end_mean, dt)
    # the start's ψ and r: lines through the last RATE_FIT_S, not single samples, which carry the
    # gyro's noise and the waves' yaw at 3 s (each 0.1 deg/s of r0 is T × 0.1 deg at the end)
    state = [trailing_line_end(rec.psi_deg, starts, end_mean, START_FIT_DEGREE),
             trailing_line_end(rec.r_deg_s, starts, end_mean, START_FIT_DEGREE)]
    if model == "nomoto2":
        state.append(trailing_line_end(rec.r_deg_s, starts, max(3, end_mean), 2, slope=True) / dt)
    state = np.array(state)
    zero_bias = {**params, "delta0_deg": 0.0}
    for step in range(ahead):
        j = starts + step
        h = t[j + 1] - t[j]
        d0 = rec.delta_deg[j] - bias
        rate = (rec.delta_deg[j + 1] - rec.delta_deg[j]) / h
        k1 = structures.rhs(model, state, d0, zero_bias, 0.0, rate)
        k2 = structures.rhs(model, state + 0.5 * h * k1, d0 + 0.5 * h * rate, zero_bias, 0.0, rate)
        k3 = structures.rhs(model, state + 0.5 * h * k2, d0 + 0.5 * h * rate, zero_bias, 0.0, rate)
        k4 = structures.rhs(model, state + h * k3, d0 + h * rate, zero_bias, 0.0, rate)
        state = state + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return starts + ahead, state[0]


def validate(result: Mapping[str, Any], record: Any, horizon_s: float | None = None,
             window_s: tuple[float, float] | None = None, rate_fit_s: float = RATE_FIT_S
             ) -> dict[str, Any]:
    """One entry of the JSON's ``validation`` list for a record (a hil.ident.SteeringLog), the
    model taken from the JSON object ``result`` alone; with the arrays for a plot under the
    private key ``_curves`` (t_s, psi_deg, free_run_psi_deg, horizon end t_s and ψ̂).
    rate_fit_s: the stretch the prediction's start state is fitted over (module docstring); on a
    noise-free record a tenth of a second makes the predictions exact, the default's lines cost
    a few points there (they cut a rudder switch's bend) and gain more on a noisy one."""
    model = model_from_json(result)
    rec = validation_record(record, window_s)
    params = model.at_speed(rec.speed_m_s)
    r_dot0 = 0.0
    if model.model == "nomoto2":
        first = rec.t_s <= rec.t_s[0] + max(rate_fit_s, 2.5 * float(np.median(np.diff(rec.t_s))))
        r_dot0 = _rate_slope(rec.t_s[first], rec.r_deg_s[first])
    psi_free = free_run(model.model, params, rec.t_s, rec.delta_deg, float(rec.psi_deg[0]),
                        float(rec.r_deg_s[0]), r_dot0)
    free_fit = nrmse_fit_percent(rec.psi_deg, psi_free)
    out: dict[str, Any] = {"source": rec.source, "fit_percent": free_fit,
                           "window": [float(rec.t_s[0]), float(rec.t_s[-1])], "horizon_s": None,
                           "free_run_fit_percent": free_fit, "speed_m_s": rec.speed_m_s,
                           "parameters_used": params}
    curves = {"t_s": rec.t_s, "psi_deg": rec.psi_deg, "free_run_psi_deg": psi_free}
    if horizon_s is not None:
        ends, psi_ahead = horizon_predictions(model.model, params, rec, horizon_s, rate_fit_s)
        out["fit_percent"] = nrmse_fit_percent(rec.psi_deg[ends], psi_ahead)
        out["horizon_s"] = float(horizon_s)
        out["predictions"] = int(ends.size)
        curves.update(horizon_t_s=rec.t_s[ends], horizon_psi_deg=psi_ahead)
    for key in ("fit_percent", "free_run_fit_percent"):
        if not math.isfinite(out[key]):
            out[key] = None  # JSON has no NaN: a constant heading, or a model that diverged
    out["_curves"] = curves
    return out


def recompute_fit(result: Mapping[str, Any], record: Any, horizon_s: float | None = None,
                  window_s: Sequence[float] | None = None) -> float:
    """The fit (%) of the model in a `hil identify --json` object on a record, from the JSON's
    numbers alone: free run without horizon_s, else the horizon_s-ahead prediction (NaN where
    the JSON's entry is null)."""
    window = None if window_s is None else (float(window_s[0]), float(window_s[1]))
    fit = validate(result, record, horizon_s, window)["fit_percent"]
    return math.nan if fit is None else float(fit)
