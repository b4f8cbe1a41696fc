"""The zenoh ground link: authenticated commands in, state/pose/health/events out (docs/ground.md)."""
