"""Pure, typed building blocks shared by the daemon and the sim: no sockets, no clocks read here."""
