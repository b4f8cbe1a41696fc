"""Motion-capture sources (Vicon Tracker UDP, OptiTrack NatNet, zenoh): pure parsers and poll-style edges."""
