"""The commander's and its tasks' parameters (PX4 names, declared once with ``param()``),
and what they derive from the nominal model."""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.params.spec import param


@dataclass(frozen=True)
class Settings:
    """The commander's parameters (PX4 names); the two plain fields are fixed choices."""

    takeoff_alt: float = param("MIS_TAKEOFF_ALT", 2.5, 0.2, 100.0, "m", "takeoff altitude above home")
    land_speed: float = param("MPC_LAND_SPEED", 0.7, 0.1, 5.0, "m/s", "AUTO.LAND descent speed")
    rtl_alt: float = param("RTL_RETURN_ALT", 5.0, 0.5, 500.0, "m",
                           "RTL return altitude above home (PX4: 60)")
    acceptance_radius: float = param("NAV_ACC_RAD", 0.3, 0.05, 50.0, "m", "waypoint acceptance radius")
    disarm_land_delay: float = param("COM_DISARM_LAND", 2.0, 0.0, 30.0, "s", "disarm this long after landing")
    disarm_preflight: float = param("COM_DISARM_PRFLT", 10.0, 0.0, 300.0, "s",
                                    "disarm when armed without takeoff")
    cruise_speed: float = param("MPC_XY_CRUISE", 2.0, 0.1, 20.0, "m/s",
                                "mission cruise speed, capped by MPC_XY_VEL_MAX")
    xy_vel_max: float = param("MPC_XY_VEL_MAX", 2.0, 0.1, 20.0, "m/s",
                              "horizontal speed cap of every mode (the reference model's)")
    rtl_type: int = param("RTL_TYPE", 0, 0, 3, "", "RTL destination: 0 closest of home and rally "
                          "points, 1 the closest rally point (home without one); 2, 3 (mission "
                          "landing) fly as 0", integer=True)
    orbit_rad_max: float = param("MC_ORBIT_RAD_MAX", 100.0, 1.0, 10000.0, "m",
                                 "largest orbit radius (PX4: 1000)")
    orbit_yaw_mode: int = param("MC_ORBIT_YAW_MOD", 0, 0, 4, "", "orbit yaw when DO_ORBIT says "
                                "unchanged: 0 front to centre, 1 initial heading, 2 uncontrolled, "
                                "3 tangent, 4 RC (held)", integer=True)
    takeoff_accept: float = 0.10  # altitude error at which a takeoff is done [m]
    offboard_z_speed: float = 1.0  # a position-only z among feedforward axes moves this fast [m/s]


def hover_thrust(model) -> float:
    """The collective thrust (fraction of full thrust) that holds the nominal model
    (an :class:`~sil_contract.airframe.Airframe`) in hover."""
    return model.m * model.g / model.thrust_max
