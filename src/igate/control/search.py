"""The bounded search: one yaw sweep per absence episode.

An *absence episode* is a maximal stretch in which nothing is seen — no face of any
identity and no hand.  It begins at the last sighting (or at arming) and ends at the
next sighting.  Once it has lasted ``after_s`` (10 s) the aircraft yaws clockwise at
``yaw_rc`` (13 = ≈13 °/s at the emulator's 100 °/s full scale) for ``duration_s``
(28 s): 28 × 13 = 364°, one full turn (the paper's earlier 5 s sweep covered a median
60°).  Then it hovers until something is seen; only after that can a new episode,
and so a new sweep, begin.

The sweep clock starts when SEARCH is actually entered (the hold rule or a safety
mode may delay it) and keeps running if a safety mode interrupts it, so an episode
never yaws for more than ``duration_s`` in total.
"""

from __future__ import annotations

from dataclasses import dataclass

from igate.config import ControlConfig
from igate.control.commands import RcCommand

_EPS_S = 1e-9  # float slack for comparisons of sums of 0.1 s ticks


@dataclass(frozen=True, slots=True, kw_only=True)
class SearchSweep:
    """The search sweep's constants: no defaults here (paper: 10 s, 28 s; ControlConfig)."""

    after_s: float
    duration_s: float
    yaw_rc: int

    def __post_init__(self) -> None:
        if not (self.after_s >= 0.0 and self.duration_s >= 0.0):
            raise ValueError(
                f"SearchSweep: after_s and duration_s must be >= 0, got {self.after_s!r}, {self.duration_s!r}"
            )
        RcCommand(yaw=self.yaw_rc)  # validates -100..100

    @classmethod
    def from_config(cls, cfg: ControlConfig) -> "SearchSweep":
        """Yaw rc from ``search_yaw_rc()``."""
        return cls(after_s=cfg.search_after_s, duration_s=cfg.search_duration_s, yaw_rc=cfg.search_yaw_rc())

    def absent_long_enough(self, *, now_s: float, last_seen_s: float) -> bool:
        return now_s - last_seen_s >= self.after_s - _EPS_S

    def finished(self, *, now_s: float, started_s: float | None) -> bool:
        """This episode's sweep has run its full duration."""
        return started_s is not None and now_s - started_s >= self.duration_s - _EPS_S

    def due(self, *, now_s: float, last_seen_s: float, started_s: float | None) -> bool:
        """SEARCH's condition: absent ≥ after_s and this episode's sweep not yet finished."""
        return self.absent_long_enough(now_s=now_s, last_seen_s=last_seen_s) and not self.finished(
            now_s=now_s, started_s=started_s
        )

    def command(self) -> RcCommand:
        """Clockwise yaw only: the camera pans the room at constant height and position."""
        return RcCommand(yaw=self.yaw_rc)

    def sweep_deg(self, *, full_scale_yaw_deg_s: float = 100.0) -> float:
        """Nominal coverage of one sweep (364° with the defaults)."""
        return self.duration_s * self.yaw_rc * full_scale_yaw_deg_s / 100.0
