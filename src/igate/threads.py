"""Bounded shutdown of the link's worker threads and child processes, and the pipe reader they share."""

from __future__ import annotations

import logging
import threading
from typing import Any, Callable

log = logging.getLogger(__name__)


def join_bounded(thread: threading.Thread | None, *, timeout_s: float, what: str) -> None:
    """Join ``thread`` for at most ``timeout_s``; warn (never hang) if it is still alive."""
    if thread is None:
        return
    thread.join(timeout=timeout_s)
    if thread.is_alive():
        log.warning("%s did not stop within %.1f s", what, timeout_s)


def reap_process(proc: Any, timeout_s: float) -> None:
    """Join a multiprocessing child for ``timeout_s``, then terminate, then kill (never hang)."""
    proc.join(timeout_s)
    if proc.is_alive():
        proc.terminate()
        proc.join(timeout_s)
    if proc.is_alive():
        proc.kill()
        proc.join(timeout_s)


def pump_child_messages(get_conn: Callable[[], Any], handle: Callable[[tuple], None],
                        on_lost: Callable[[], None], stopping: threading.Event, *, what: str) -> None:
    """A child process's reader thread: hand each message of ``get_conn()`` to ``handle``.

    Reads until the connection is gone (``get_conn()`` returns None, or EOF once
    ``stopping`` is set, so the child's last messages are still read); EOF while not
    stopping means the child died: ``on_lost()`` (restart it) and read the new one.
    One message that ``handle`` fails on is logged, never fatal.
    """
    while True:
        conn = get_conn()
        if conn is None:
            return
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            if stopping.is_set():
                return
            on_lost()
            continue
        try:
            handle(msg)
        except Exception:  # one bad message must not stop the reader
            log.exception("%s: process reader failed on %r", what, msg[0] if msg else msg)
