"""The world process: the paper's quadrotor plant, integrated in lockstep with the autopilot."""
