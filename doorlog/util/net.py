"""Is anything listening? A clear error at once instead of a client's minutes of retries."""

from __future__ import annotations

import socket


def not_listening(host: str, port: int, timeout_s: float = 5.0) -> str | None:
    """Why nothing accepts a TCP connection at ``host:port``, or None when something does."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return None
    except OSError as exc:
        return exc.strerror or str(exc)
