"""The vehicle's MAVLink face: routing, commands, telemetry, parameter and mission protocols."""
