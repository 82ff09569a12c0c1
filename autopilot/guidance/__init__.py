"""What the vehicle should fly: modes, missions, offboard setpoints, failsafes (pure, sim time)."""
