"""The daemon's MAVLink links to FC1 and FC2 (pymavlink edge, sessions, telemetry)."""
