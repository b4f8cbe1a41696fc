"""STATUSTEXT: the daemon's Event severities as MAV_SEVERITY, and texts split into 50-character chunks."""

from __future__ import annotations

from dataclasses import dataclass

STATUSTEXT_CHUNK = 50

# MAV_SEVERITY: 0 EMERGENCY, 1 ALERT, 2 CRITICAL, 3 ERROR, 4 WARNING, 5 NOTICE, 6 INFO, 7 DEBUG
SEVERITY = {
    "emergency": 0,
    "alert": 1,
    "critical": 2,
    "error": 3,
    "warning": 4,
    "notice": 5,
    "info": 6,
    "debug": 7,
}


def mav_severity(severity: str) -> int:
    """An Event's severity word as MAV_SEVERITY; unknown words are sent as WARNING (never silently INFO)."""
    return SEVERITY.get(severity.lower(), SEVERITY["warning"])


@dataclass(frozen=True, slots=True)
class TextChunk:
    text: bytes  # at most 50 bytes
    id: int  # 0 = a single-chunk message; else the same id on every chunk of one message
    chunk_seq: int


def chunks(text: str, message_id: int) -> list[TextChunk]:
    """``text`` as STATUSTEXT chunks (MAVLink 2's id/chunk_seq); ``message_id`` in 1..65535 for long texts.

    Split on UTF-8 bytes without cutting a character; a text of 50 bytes or fewer is one chunk with id 0.
    A long text whose last chunk is exactly 50 bytes gets an empty terminating chunk, as the protocol asks.
    """
    raw = text.encode("utf-8")
    if len(raw) <= STATUSTEXT_CHUNK:
        return [TextChunk(raw, 0, 0)]
    parts: list[bytes] = []
    start = 0
    while start < len(raw):
        end = min(start + STATUSTEXT_CHUNK, len(raw))
        while end < len(raw) and (raw[end] & 0xC0) == 0x80:  # do not split inside a UTF-8 character
            end -= 1
        parts.append(raw[start:end])
        start = end
    if len(parts[-1]) == STATUSTEXT_CHUNK:
        parts.append(b"")
    mid = (message_id - 1) % 65535 + 1
    return [TextChunk(p, mid, i) for i, p in enumerate(parts)]
