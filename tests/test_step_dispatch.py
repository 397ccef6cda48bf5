"""hil.core.step.Gateway takes each sample by a method looked up by its type; a sample of a subclass
of a sample type (not in the lookup) is taken by the isinstance chain, exactly as its base."""
from __future__ import annotations

from hil.base.samples import ActuatorState, Heading, PositionFix, PositionSigma, RateOfTurn
from hil.config.mission import load_mission
from hil.core.step import Gateway


class LateFix(PositionFix):
    pass


class LateHeading(Heading):
    pass


class LateRate(RateOfTurn):
    pass


def sail(subclassed: bool) -> list:
    mission = load_mission()
    gateway = Gateway(mission)
    north_m, east_m = mission.route.waypoints_m[0]
    lat_deg, lon_deg = mission.frame.to_geodetic(north_m, east_m)
    fix_type, heading_type, rate_type = ((LateFix, LateHeading, LateRate) if subclassed
                                         else (PositionFix, Heading, RateOfTurn))
    out = []
    for k in range(1, 60):
        t_s = k / 10.0
        samples = [heading_type(t_s - 0.05, 30.0 + 0.1 * k, "A"), rate_type(t_s - 0.05, 0.5),
                   ActuatorState(t_s - 0.02, 0.0, 300.0)]
        if k % 5 == 0:
            samples += [fix_type(t_s - 0.04, lat_deg, lon_deg, 2, 9, 0.9, None),
                        PositionSigma(t_s - 0.04, 0.4, 0.5, None)]
        result = gateway.step(t_s, samples)
        out.append(((result.command.rudder_cmd_deg, result.command.propeller_cmd), result.mode,
                    [(record.topic, record.t_s, record.message) for record in result.records]))
    return out


def test_a_subclass_of_a_sample_type_is_taken_as_its_base() -> None:
    plain = sail(subclassed=False)
    assert any(topic == "/gyro/heading" for _, _, records in plain for topic, _, _ in records)
    assert any(topic == "/dgps/fix" for _, _, records in plain for topic, _, _ in records)
    assert sail(subclassed=True) == plain
