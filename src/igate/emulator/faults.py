"""Seeded, per-channel fault injection for the emulator.

Real radio behaviour worth reproducing (notes section 6): reply loss, late
and duplicated replies, ``forced stop`` out of sequence, state loss in bursts,
frozen telemetry, battery jumps, video loss bursts and multi-second stalls,
encoder restarts (with SPS/PPS missing afterwards), reduced frame rates.

Determinism: each channel (``reply``, ``state``, ``video``) draws from its own
``random.Random(f"{seed}/{channel}")`` (string seeds are hashed with SHA-512
by ``random``, independent of PYTHONHASHSEED), so the decisions on one channel
depend only on the seed and on how many datagrams that channel has sent —
not on thread timing or on the other channels.

:class:`FaultConfig` is frozen; the emulator swaps it atomically at run time
(``Emulator.set_faults(**changes)``).  Time-scheduled faults (stalls, battery
jumps, encoder restarts) are given in seconds since the emulator started.
"""

from __future__ import annotations

import dataclasses
import random
from dataclasses import dataclass

__all__ = ["FaultConfig", "FaultInjector", "ReplyPlan"]


def _prob(name: str, v: float) -> None:
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"FaultConfig.{name} must be a probability in [0, 1], got {v}")


def _range(name: str, r: tuple[float, float]) -> None:
    if len(r) != 2 or r[0] < 0 or r[1] < r[0]:
        raise ValueError(f"FaultConfig.{name} must be (lo, hi) with 0 <= lo <= hi, got {r}")


@dataclass(frozen=True)
class FaultConfig:
    """All injected faults; the defaults inject nothing."""

    seed: int = 0
    # --- replies (port 8889)
    reply_loss: float = 0.0  # P(a reply datagram is dropped)
    reply_delay: float = 0.0  # P(a reply is delayed by reply_delay_s)
    reply_delay_s: tuple[float, float] = (0.5, 3.0)
    reply_duplicate: float = 0.0  # P(a reply is sent twice)
    reply_duplicate_gap_s: float = 0.05
    reply_reorder: float = 0.0  # P(a reply is held back and sent after the next one)
    reply_reorder_max_s: float = 2.0  # a held reply goes out after this even if nothing follows
    spurious_forced_stop: float = 0.0  # P(an extra 'forced stop' follows a reply, out of sequence)
    error_replies: tuple[tuple[str, str], ...] = ()  # (command name, reply) e.g. ("takeoff", "error No valid imu")
    boot_packet: bool = False  # send a binary 0xCC packet before the first reply (fresh boot)
    # --- state (port 8890)
    state_loss: float = 0.0  # P(a state datagram is dropped)
    state_burst: float = 0.0  # P(a loss burst starts at a state datagram)
    state_burst_len: tuple[int, int] = (5, 30)  # datagrams per burst (10 Hz: 0.5-3 s)
    state_freezes: tuple[tuple[float, float], ...] = ()  # (t_start_s, duration_s): repeat the last state
    battery_jumps: tuple[tuple[float, float], ...] = ()  # (t_s, new battery %)
    # --- video (port 11111)
    video_burst: float = 0.0  # P(a loss burst starts at a video datagram)
    video_burst_len: tuple[int, int] = (3, 40)  # datagrams per burst
    video_stalls: tuple[tuple[float, float], ...] = ()  # (t_start_s, duration_s): nothing is sent
    encoder_restarts: tuple[float, ...] = ()  # t_s of encoder restarts
    parameter_sets_after_restart: bool = True  # False: SPS/PPS never sent again after a restart
    new_port_after_restart: bool = False  # True: the restarted encoder sends from a new source port
    fps_cap: float | None = None  # 4..30; None = no cap

    def __post_init__(self) -> None:
        for name in ("reply_loss", "reply_delay", "reply_duplicate", "reply_reorder", "spurious_forced_stop",
                     "state_loss", "state_burst", "video_burst"):
            _prob(name, getattr(self, name))
        _range("reply_delay_s", self.reply_delay_s)
        _range("state_burst_len", self.state_burst_len)
        _range("video_burst_len", self.video_burst_len)
        if self.fps_cap is not None and not 4.0 <= self.fps_cap <= 30.0:
            raise ValueError(f"FaultConfig.fps_cap must be within 4..30 fps or None, got {self.fps_cap}")
        for name in ("state_freezes", "video_stalls"):
            for t0, dur in getattr(self, name):
                if t0 < 0 or dur < 0:
                    raise ValueError(f"FaultConfig.{name}: (t_start_s, duration_s) must be >= 0, got {(t0, dur)}")
        for t, pct in self.battery_jumps:
            if t < 0 or not 0 <= pct <= 100:
                raise ValueError(f"FaultConfig.battery_jumps: (t_s >= 0, 0..100 %) expected, got {(t, pct)}")

    def replace(self, **changes: object) -> "FaultConfig":
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"FaultConfig has no field(s) {sorted(unknown)}")
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def error_reply_for(self, cmd_name: str) -> str | None:
        for name, reply in self.error_replies:
            if name == cmd_name:
                return reply
        return None


@dataclass(frozen=True)
class ReplyPlan:
    """What to do with one reply: send at these delays (s); empty = dropped.
    ``hold`` = keep it back until the next reply went out (reordering);
    ``forced_stop_after_s`` = also send an unsolicited 'forced stop'."""

    delays_s: tuple[float, ...]
    hold: bool = False
    forced_stop_after_s: float | None = None


class FaultInjector:
    """Per-channel random decisions under a :class:`FaultConfig`."""

    def __init__(self, config: FaultConfig | None = None) -> None:
        self.config = config or FaultConfig()
        self._rng = {ch: random.Random(f"{self.config.seed}/{ch}") for ch in ("reply", "state", "video")}
        self._state_burst_left = 0
        self._video_burst_left = 0

    def reconfigure(self, config: FaultConfig) -> None:
        """Swap the configuration; a new seed restarts the random streams."""
        if config.seed != self.config.seed:
            self._rng = {ch: random.Random(f"{config.seed}/{ch}") for ch in ("reply", "state", "video")}
        self.config = config

    # --- replies: a fixed number of draws per reply keeps the stream aligned
    def plan_reply(self) -> ReplyPlan:
        c, rng = self.config, self._rng["reply"]
        u_loss, u_delay, u_dup, u_reorder, u_fs = (rng.random() for _ in range(5))
        delay_s = rng.uniform(*c.reply_delay_s)
        if u_loss < c.reply_loss:
            return ReplyPlan(())
        base = delay_s if u_delay < c.reply_delay else 0.0
        delays = (base, base + c.reply_duplicate_gap_s) if u_dup < c.reply_duplicate else (base,)
        fs = base + 0.02 if u_fs < c.spurious_forced_stop else None
        return ReplyPlan(delays, hold=u_reorder < c.reply_reorder, forced_stop_after_s=fs)

    # --- state
    def drop_state(self) -> bool:
        c, rng = self.config, self._rng["state"]
        u_loss, u_burst = rng.random(), rng.random()
        burst_len = rng.randint(*c.state_burst_len)
        if self._state_burst_left > 0:
            self._state_burst_left -= 1
            return True
        if u_burst < c.state_burst:
            self._state_burst_left = burst_len - 1
            return True
        return u_loss < c.state_loss

    # --- video
    def drop_video_datagram(self) -> bool:
        c, rng = self.config, self._rng["video"]
        u_burst = rng.random()
        burst_len = rng.randint(*c.video_burst_len)
        if self._video_burst_left > 0:
            self._video_burst_left -= 1
            return True
        if u_burst < c.video_burst:
            self._video_burst_left = burst_len - 1
            return True
        return False

    # --- schedules (t_s = seconds since the emulator started)
    def state_frozen(self, t_s: float) -> bool:
        return any(t0 <= t_s < t0 + dur for t0, dur in self.config.state_freezes)

    def video_stalled(self, t_s: float) -> bool:
        return any(t0 <= t_s < t0 + dur for t0, dur in self.config.video_stalls)
