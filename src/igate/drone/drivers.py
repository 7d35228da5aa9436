"""The driver contract the runtime programs against (issue 15.3): ``Link``, ``RcSink``,
``VideoSource`` as :class:`typing.Protocol`\\ s instead of ``Any``.

Implementations: :class:`igate.drone.link.TelloLink` (a ``Link``, over UDP to a Tello
or the emulator); :class:`igate.drone.rc.RcSender` and
:class:`igate.drone.rc_process.ProcessRcSender` (``RcSink``: the 10 Hz sender, a thread
or its own process); :class:`igate.drone.video.VideoReceiver` and
:class:`igate.drone.video_process.ProcessVideoReceiver` (``VideoSource``).  The frames
a ``VideoSource`` decodes reach the flight step through :mod:`igate.frames`
(``DroneFrameSource``).  ``tests/test_frames_contract.py`` checks the real link on
the emulator against these.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

from igate.drone.protocol import Reply
from igate.drone.rc import RcSendRecord
from igate.drone.state import StateSample
from igate.frames import FrameRead, LatestFrameBuffer


class StateFeed(Protocol):
    """Telemetry as the link receives it (``StateListener``)."""

    def latest(self) -> StateSample | None: ...

    def age_s(self, now: float | None = None) -> float: ...


@runtime_checkable
class RcSink(Protocol):
    """Where setpoints go: transmitted at the RC rate with a TTL (zeros when stale)."""

    on_record: Callable[[RcSendRecord], None] | None  # one call per transmission (any thread)

    def set_setpoint(self, *, roll: int, pitch: int, throttle: int, yaw: int, t_setpoint: float) -> None: ...

    def hover(self) -> None: ...

    def suppress_transmit(self, on: bool) -> None: ...

    def pause(self) -> None: ...

    def resume(self) -> None: ...

    def stop(self, *, join_timeout_s: float = 1.0) -> None: ...


class DrivenRcSink(RcSink, Protocol):
    """An ``RcSink`` the caller paces itself (no drone: the loop ticks it on the grid)."""

    def tick(self, now: float, *, deadline_s: float | None = None) -> RcSendRecord | None: ...


@runtime_checkable
class VideoSource(Protocol):
    """The drone's video receiver: decodes into ``buffer`` from ``start()`` to ``stop()``."""

    buffer: LatestFrameBuffer
    on_access_unit: Callable[..., None] | None

    def start(self) -> None: ...

    def stop(self, *, join_timeout_s: float = 1.0) -> None: ...

    @property
    def video_reconnects(self) -> int: ...


@runtime_checkable
class Link(Protocol):
    """The aircraft: commands, telemetry, RC and video (``TelloLink``)."""

    drone_ip: str
    rc: RcSink
    state: StateFeed | None
    video: VideoSource | None
    takeoff_timeout_s: float
    last_motion: tuple[str, float] | None
    link_rehandshakes: int
    state_tap: Callable[[StateSample], None] | None
    video_tap: Callable[..., None] | None
    command_tap: Callable[[Any], None] | None  # every CommandRecord (any thread)

    @property
    def connected(self) -> bool: ...

    @property
    def video_reconnects(self) -> int: ...

    def connect(self) -> None: ...

    def close(self) -> None: ...

    def send_command(self, name: str, *args: Any, timeout_s: float | None = None) -> Reply: ...

    def takeoff(self) -> None: ...

    def land(self) -> None: ...

    def emergency(self) -> None: ...

    def battery_pct(self) -> int: ...

    def streamon(self) -> None: ...

    def get_frame(self, *, newer_than_seq: int | None = None, timeout_s: float = 0.0) -> FrameRead | None: ...
