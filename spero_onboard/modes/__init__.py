"""The 11-state flight-mode machine (SPEC section 4): ``transition`` (pure) and ``FlightModeCore``."""
