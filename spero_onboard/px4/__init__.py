"""PX4 integration: the boards' parameter files, the preflight parameter check, the global origin."""
