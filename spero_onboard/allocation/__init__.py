"""Control outputs -> FC1's six calibrated actuator sets, and their kill values."""
