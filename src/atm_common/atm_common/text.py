"""Text that arrives from the wire (callsigns, names, reasons) and goes back out in logs, statuses
and replies."""

from __future__ import annotations

#: Characters of a received string kept when it is echoed (a log line, /diagnostics, a status
#: message).
MAX_ECHO = 200


def bounded(text: str, limit: int = MAX_ECHO) -> str:
    """``text`` cut to ``limit`` characters, with its length said when cut (a received string is
    never echoed whole)."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"
