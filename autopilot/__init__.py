"""The flight-stack process: the paper's backstepping cascade, modes, and a MAVLink vehicle."""
