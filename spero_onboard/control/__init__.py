"""Controllers: rotor speed / homing, the cascaded yaw loop with d_yaw, gains and stability checks."""
