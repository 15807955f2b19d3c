"""Motion timing: time-optimal path parameterisation under velocity, acceleration and torque limits (``topp``)."""
