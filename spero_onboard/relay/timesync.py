"""The TIMESYNC responder logic (pure). The daemon is the one responder per FC (SPEC section 3)."""

from __future__ import annotations


def timesync_reply(tc1: int, ts1: int, now_ns: int) -> tuple[int, int] | None:
    """Answer a TIMESYNC request: (tc1, ts1) to send back, or None when nothing is to be sent.

    A request has ``tc1 == 0``; the reply carries ``tc1`` = our monotonic clock in ns (the same clock that
    stamps ODOMETRY ``time_usec``) and the request's ``ts1``. A message with ``tc1 != 0`` is an answer
    (to someone's request) and is never answered again.
    """
    if tc1 != 0:
        return None
    return now_ns, ts1
