"""The daemon: DaemonCore (one tick), Daemon (the asyncio program), pilot inputs, preflight, geofence."""
