"""The drone's video as a :class:`igate.frames.FrameSource`.

The link owns the receiver (``streamon`` starts it, ``close()`` stops it), so this
source's lifecycle only opens and closes the hand-out: before ``start()`` and after
``stop()`` ``get`` returns None at once.  The video never ends by itself
(``exhausted`` is False): a stall is the watchdog's business, not the consumer's.
"""

from __future__ import annotations

from igate.drone.drivers import Link
from igate.frames import FrameRead, SourceLifecycle


class DroneFrameSource(SourceLifecycle):
    def __init__(self, link: Link) -> None:
        self.link = link
        self._open = False

    def start(self) -> None:
        self._open = True

    def stop(self) -> None:
        self._open = False

    @property
    def exhausted(self) -> bool:
        return False

    def get(self, *, newer_than_seq: int | None = None, timeout_s: float = 0.0) -> FrameRead | None:
        if not self._open:
            return None
        return self.link.get_frame(newer_than_seq=newer_than_seq, timeout_s=timeout_s)
