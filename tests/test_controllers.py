"""Track and speed controllers (hil/core/controllers.py): gains, signs, saturation, anti-windup, the
tuning rule."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hil.core.controllers import (
    STATE_NAMES,
    LqgGains,
    LqgTrackController,
    PdpiGains,
    PdpiTrackController,
    SpeedController,
    SpeedGains,
    _conditional_integral,
    natural_frequency_rad_s,
    pd_gains_from_nomoto,
)
from hil.core.estimator import Estimate
from hil.core.guidance import GuidanceOutput


def est(psi_deg: float = 0.0, v_m_s: float = 0.0, r_deg_s: float = 0.0, u_m_s: float = 0.8) -> Estimate:
    return Estimate(north_m=0.0, east_m=0.0, psi_deg=psi_deg, u_m_s=u_m_s, v_m_s=v_m_s, r_deg_s=r_deg_s)


def guide(cross_track_m: float = 0.0, psi_k_deg: float = 0.0, switched: bool = False) -> GuidanceOutput:
    return GuidanceOutput(leg=0, legs_total=3, psi_k_deg=psi_k_deg, cross_track_m=cross_track_m,
                          speed_set_m_s=0.8, distance_to_waypoint_m=100.0, switched=switched, finished=False)


# -- gains ----------------------------------------------------------------------------------------

def test_default_gains_are_the_papers() -> None:
    assert LqgGains() == LqgGains(k1=10.67, k2=19.92, k3=1.60, k4=2.1215, k5=0.01)   # Table 4
    assert PdpiGains() == PdpiGains(kp=1.95, kd=92.5, k4=2.1215, k5=0.01)           # Table 5
    assert SpeedGains() == SpeedGains(kp=500.0, ki=0.01)                            # Table 6
    assert STATE_NAMES == ("v_m_s", "r_deg_s", "heading_error_deg", "cross_track_m",
                           "cross_track_integral_m_s")
    np.testing.assert_array_equal(LqgGains().feedback_vector(), [10.67, 19.92, 1.60, 2.1215, 0.01])
    np.testing.assert_array_equal(PdpiGains().feedback_vector(), [0.0, 92.5, 1.95, 2.1215, 0.01])


def test_pd_gains_from_nomoto_reproduce_the_briefs_numbers() -> None:
    # brief: Nomoto K = 0.02193 1/s, T = 41.26 s from Table 3, with ω_b = 0.0247, ζ = 0.83 (eq. 41-43)
    gains = pd_gains_from_nomoto(0.02193, 41.26)
    assert gains.kp == pytest.approx(1.66, abs=0.01)
    assert gains.kd == pytest.approx(47.2, abs=0.1)
    assert (gains.k4, gains.k5) == (2.1215, 0.01)
    # identified K is negative with our rudder sign: same gains
    assert pd_gains_from_nomoto(-0.02193, 41.26) == gains
    # ω_n from eq. 43 by hand: ζ² = 0.6889, sqrt(4ζ⁴ − 4ζ² + 2) = 1.06898, ω_n = 0.0247 / 0.83137
    natural = 0.0247 / math.sqrt(1 - 2 * 0.6889 + math.sqrt(4 * 0.6889 ** 2 - 4 * 0.6889 + 2))
    assert natural == pytest.approx(0.02971, abs=1e-5)
    assert gains.kp == pytest.approx(natural ** 2 * 41.26 / 0.02193)


def test_natural_frequency_gives_the_closed_loop_its_bandwidth() -> None:
    """ω_n for ω_b and ζ: the loop ω_n² / (s² + 2ζω_n s + ω_n²) is down to 1/√2 at exactly ω_b
    (the definition eq. 41–43 invert), and at ζ = 1/√2 the two frequencies are one."""
    for bandwidth, damping in [(0.0247, 0.83), (0.05, 0.5), (0.01, 1.2)]:
        wn = natural_frequency_rad_s(bandwidth, damping)
        gain = abs(wn ** 2 / complex(wn ** 2 - bandwidth ** 2, 2 * damping * wn * bandwidth))
        assert gain == pytest.approx(1 / math.sqrt(2), rel=1e-12)
    assert natural_frequency_rad_s(0.03, 1 / math.sqrt(2)) == pytest.approx(0.03, rel=1e-12)


def test_pd_gains_refuse_nonsense() -> None:
    with pytest.raises(ValueError):
        pd_gains_from_nomoto(0.0, 41.26)
    with pytest.raises(ValueError):
        pd_gains_from_nomoto(0.02, -1.0)


# -- signs and the state-feedback law ---------------------------------------------------------------

def test_lqg_law_in_degrees() -> None:
    controller = LqgTrackController()
    delta = controller.update(0.0, est(psi_deg=3.0, v_m_s=0.05, r_deg_s=0.2), guide(cross_track_m=1.5))
    assert delta == pytest.approx(10.67 * 0.05 + 19.92 * 0.2 + 1.60 * 3.0 + 2.1215 * 1.5)


def test_pdpi_law_in_degrees() -> None:
    controller = PdpiTrackController()
    # e_ψ = ψ_k − ψ = −3, r_ψ = −r = −0.02: δ = −K_P e_ψ − K_D r_ψ + k4 y (v is not fed back)
    delta = controller.update(0.0, est(psi_deg=13.0, v_m_s=0.3, r_deg_s=0.02), guide(1.5, psi_k_deg=10.0))
    assert delta == pytest.approx(1.95 * 3.0 + 92.5 * 0.02 + 2.1215 * 1.5)


@pytest.mark.parametrize("make", [LqgTrackController, PdpiTrackController])
def test_signs_positive_rudder_turns_back_towards_the_leg(make) -> None:
    # positive δ turns the bow to port (hil/base/frames.py): a boat to starboard of the leg, or heading
    # to starboard of it, or turning to starboard, gets positive rudder
    assert make().update(0.0, est(), guide(cross_track_m=2.0)) > 0.0
    assert make().update(0.0, est(), guide(cross_track_m=-2.0)) < 0.0
    assert make().update(0.0, est(psi_deg=5.0), guide()) > 0.0
    assert make().update(0.0, est(r_deg_s=0.1), guide()) > 0.0


@pytest.mark.parametrize("make", [LqgTrackController, PdpiTrackController])
def test_heading_error_is_wrapped(make) -> None:
    # ψ = 179, ψ_k = −179: 2 deg to port of the leg, not 358 to starboard
    delta = make().update(0.0, est(psi_deg=179.0), guide(psi_k_deg=-179.0))
    gain = make().gains.k3 if make is LqgTrackController else make().gains.kp
    assert delta == pytest.approx(-2.0 * gain)


@pytest.mark.parametrize("make", [LqgTrackController, PdpiTrackController])
def test_update_is_exactly_the_feedback_vector(make) -> None:
    # the linear closed-loop tests use feedback_vector(): it must be what update() computes
    rng = np.random.default_rng(5)
    for _ in range(20):
        controller = make()
        controller.cross_track_integral_m_s = rng.uniform(-50, 50)
        x = [rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3), rng.uniform(-5, 5), rng.uniform(-3, 3),
             controller.cross_track_integral_m_s]
        psi_k = rng.uniform(-180, 180)
        delta = controller.update(0.0, est(psi_deg=psi_k + x[2], v_m_s=x[0], r_deg_s=x[1]),
                                  guide(cross_track_m=x[3], psi_k_deg=psi_k))
        assert delta == pytest.approx(float(controller.gains.feedback_vector() @ x), abs=1e-9)


# -- saturation and anti-windup ------------------------------------------------------------------------

@pytest.mark.parametrize("make", [LqgTrackController, PdpiTrackController])
def test_saturation(make) -> None:
    assert make().update(0.1, est(), guide(cross_track_m=100.0)) == 35.0
    assert make().update(0.1, est(), guide(cross_track_m=-100.0)) == -35.0
    assert make(rudder_limit_deg=20.0).update(0.1, est(), guide(cross_track_m=100.0)) == 20.0
    with pytest.raises(ValueError):
        make(rudder_limit_deg=0.0)


def test_integral_accumulates_when_not_saturated() -> None:
    controller = LqgTrackController()
    for _ in range(10):
        controller.update(0.1, est(), guide(cross_track_m=2.0))
    assert controller.cross_track_integral_m_s == pytest.approx(2.0)
    assert not controller.saturated


def test_integral_stops_growing_while_saturated_by_the_error() -> None:
    controller = LqgTrackController()
    for _ in range(100):
        assert controller.update(0.1, est(), guide(cross_track_m=30.0)) == 35.0
    assert controller.saturated
    assert controller.cross_track_integral_m_s == 0.0


def test_integral_still_unwinds_when_saturated_the_other_way() -> None:
    # saturated at +35 by a big heading error while the boat is to port: integrating y < 0 pulls δ
    # out of saturation, so it is allowed
    controller = LqgTrackController()
    for _ in range(10):
        assert controller.update(0.1, est(psi_deg=40.0), guide(cross_track_m=-2.0)) == 35.0
    assert controller.cross_track_integral_m_s == pytest.approx(-2.0)


def test_integral_is_clamped_where_it_alone_would_saturate() -> None:
    controller = LqgTrackController(LqgGains(k4=0.0))  # y then enters only through the integral
    for _ in range(200):
        controller.update(10.0, est(psi_deg=-30.0), guide(cross_track_m=5.0))  # δ = −48 + k5·y_I
    assert controller.integral_limit_m_s == pytest.approx(35.0 / 0.01)
    assert controller.cross_track_integral_m_s == pytest.approx(3500.0)


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("k5", [0.0, 5e-324, -5e-324])
def test_an_integral_gain_too_small_to_divide_by_leaves_the_integral_unbounded(k5) -> None:
    """As a zero gain does, and quietly (numpy warned of the overflow; test_values_in_range's
    generated gains reach such values)."""
    assert LqgTrackController(LqgGains(k5=k5)).integral_limit_m_s == math.inf


@pytest.mark.parametrize("make", [LqgTrackController, PdpiTrackController])
def test_integral_resets_on_leg_switch(make) -> None:
    controller = make()
    for _ in range(50):
        controller.update(0.1, est(), guide(cross_track_m=3.0))
    assert controller.cross_track_integral_m_s == pytest.approx(15.0)
    # the switching tick starts the new leg's integral from zero, then integrates that tick's y
    controller.update(0.1, est(), guide(cross_track_m=-1.0, switched=True))
    assert controller.cross_track_integral_m_s == pytest.approx(-0.1)


def test_negative_dt_is_refused() -> None:
    with pytest.raises(ValueError):
        LqgTrackController().update(-0.1, est(), guide())
    with pytest.raises(ValueError):
        SpeedController().update(-0.1, 0.8, 0.8)


# -- speed controller ---------------------------------------------------------------------------------

def test_speed_feed_forward_is_the_speed_map() -> None:
    controller = SpeedController()
    # eq. 47: n = 292.0 u + 84.8; on speed the PI part is zero
    assert controller.update(0.1, 0.8, 0.8) == pytest.approx(292.0 * 0.8 + 84.8)
    assert controller.feed_forward(0.5) == pytest.approx(230.8)


def test_speed_pi_law() -> None:
    controller = SpeedController()
    first = controller.update(1.0, 0.7, 0.8)       # e_u = 0.1, ξ = 0 at this tick
    assert first == pytest.approx(318.4 + 500.0 * 0.1)
    second = controller.update(1.0, 0.7, 0.8)      # ξ = 0.1 now
    assert second == pytest.approx(318.4 + 50.0 + 0.01 * 0.1)
    assert controller.speed_error_integral_m == pytest.approx(0.2)


def test_speed_limits_and_anti_windup() -> None:
    controller = SpeedController(limits=(0.0, 400.0))
    for _ in range(100):
        assert controller.update(1.0, 0.0, 0.8) == 400.0   # 318.4 + 400 saturates
    assert controller.saturated and controller.speed_error_integral_m == 0.0
    assert controller.update(1.0, 2.0, 0.0) == 0.0         # 84.8 − 1000 saturates low
    assert controller.speed_error_integral_m == 0.0
    with pytest.raises(ValueError):
        SpeedController(limits=(10.0, 10.0))


@pytest.mark.parametrize("value", [0.0, -0.0, 1e-300, -1e-300, 7.5, -7.5, 35.0, -35.0, 35.000001, -1e9,
                                   math.inf, -math.inf, math.nan])
@pytest.mark.parametrize("limit", [35.0, 0.0, math.inf])
def test_the_clamp_written_out_is_min_of_max(value: float, limit: float) -> None:
    """_conditional_integral's clamp (the form the tick's code writes out) gives min(max(x, -l), l):
    the same float, its sign of zero and NaN included."""
    clamped = _conditional_integral(value, 0.0, 0.1, 0.0, limit)  # value + 0.0 * dt is value
    expected = min(max(value + 0.0 * 0.1, -limit), limit)
    assert repr(clamped) == repr(expected) and math.copysign(1.0, clamped) == math.copysign(1.0, expected)
