"""pymavlink's ``mavutil`` without what the daemon never uses (issue 16, start-up).

Importing ``pymavlink.mavutil`` imports the MAVLink 1 ``all`` dialect (for pyinstaller, inside a ``try``),
the dialect named by ``MAVLINK_DIALECT`` (``all`` by default), and, through ``mavexpression`` and
``mavextra`` (log-expression helpers, inside a ``try`` "in case numpy isn't installed"), ``quaternion`` and
so numpy: together more than a second of the daemon's start on this machine. The daemon speaks MAVLink 2
``common`` only (every connection passes ``dialect="common"``) and evaluates no log expressions. So this
module imports ``mavutil`` with ``MAVLINK_DIALECT=common`` (the environment's value put back after) and with the
two optional imports blocked the documented way (``sys.modules[name] = None`` makes an import fail, which
mavutil and mavextra tolerate); the blocks are lifted at once, so code that imports those modules itself
later still gets them (``mavextra``'s quaternion helpers stay unavailable in this process).
"""

from __future__ import annotations

import os
import sys

os.environ["MAVLINK20"] = "1"

_OPTIONAL = ("pymavlink.dialects.v10.all", "pymavlink.quaternion")
if "pymavlink.mavutil" not in sys.modules:
    blocked = [name for name in _OPTIONAL if name not in sys.modules]
    for name in blocked:
        sys.modules[name] = None  # type: ignore[assignment]
    # mavutil loads the dialect MAVLINK_DIALECT names ("all" when unset, and it then sets it to "all" in the
    # environment, which a process started by another that imported mavutil inherits): "common" for this import
    dialect = os.environ.get("MAVLINK_DIALECT")
    os.environ["MAVLINK_DIALECT"] = "common"
    try:
        from pymavlink import mavutil
    finally:
        for name in blocked:
            if name in sys.modules and sys.modules[name] is None:
                del sys.modules[name]
        if dialect is None:
            os.environ.pop("MAVLINK_DIALECT", None)
        else:
            os.environ["MAVLINK_DIALECT"] = dialect
else:
    from pymavlink import mavutil

__all__ = ["mavutil"]
