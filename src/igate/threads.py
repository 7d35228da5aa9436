"""Bounded thread shutdown shared by the link's worker threads."""

from __future__ import annotations

import logging
import threading

log = logging.getLogger(__name__)


def join_bounded(thread: threading.Thread | None, *, timeout_s: float, what: str) -> None:
    """Join ``thread`` for at most ``timeout_s``; warn (never hang) if it is still alive."""
    if thread is None:
        return
    thread.join(timeout=timeout_s)
    if thread.is_alive():
        log.warning("%s did not stop within %.1f s", what, timeout_s)
