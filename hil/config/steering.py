"""The steering model the track pilot is designed on, built from the simulator's hull (Table 2).

``hil.core.steering_model.SteeringModel`` holds A1, B1 per unit speed; this module fills it from
``sim.linearize`` (Tomera 2016, eq. 17–19, Table 2 derivatives, our actuator force model) at 1 m/s,
the one place above the core that may read the plant's parameters.
"""
from __future__ import annotations

from hil.core.steering_model import SteeringModel
from sim.actuators import ActuatorConfig
from sim.blue_lady import BLUE_LADY, HullParameters
from sim.linearize import derivatives_from_hull, sway_yaw_matrices


def steering_model(actuators: ActuatorConfig = ActuatorConfig(),
                   hull: HullParameters = BLUE_LADY) -> SteeringModel:
    """The sway–yaw model of this hull and rudder, per unit speed (see SteeringModel)."""
    derivatives = derivatives_from_hull(hull, 1.0, actuators.propulsion)
    a1, b1 = sway_yaw_matrices(derivatives, hull, 1.0)
    return SteeringModel(a_per_speed=tuple(float(x) for x in a1.ravel()),
                         b_per_speed2=tuple(float(x) for x in b1))
