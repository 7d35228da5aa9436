"""The arbiter's modes, their fixed priority order and their switching classes.

Priority, highest first (paper §III-C, plus the link-health modes of issue 6)::

    BATTERY_FAILSAFE > LINK_LOST > VIDEO_STALE > GESTURE > FACE_FOLLOW > SEARCH > HOVER

* BATTERY_FAILSAFE — battery ≤ threshold: land; latched for the arming.  It is first
  because a flat battery lands the aircraft whatever else is true (the paper's rule).
* LINK_LOST — telemetry or video absent for ``link_lost_land_s`` (5 s): land; latched
  like a failsafe.  Below the battery failsafe so a low battery is always reported as
  the reason even when the link also degraded.
* VIDEO_STALE — no new frame for ``video_stale_hover_s`` (0.5 s): hover (zero RC),
  because every perception input is then older than the loop can act on.
* GESTURE, FACE_FOLLOW, SEARCH, HOVER — the paper's operating modes.

Safety modes (the first three) switch in at once, ignoring the 1.2 s hold.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Final

from igate.vocab import MODES


class _ModeBehaviour(StrEnum):
    """What a mode means to the arbiter; the members come from :data:`igate.vocab.MODES`."""

    @property
    def rank(self) -> int:
        """0 is the highest priority; a lower rank outranks a higher one."""
        return PRIORITY.index(self)

    def outranks(self, other: "_ModeBehaviour") -> bool:
        return self.rank < other.rank

    @property
    def is_safety(self) -> bool:
        """Switches in at once, ignoring the current mode's hold."""
        return self in SAFETY_MODES

    @property
    def is_latching(self) -> bool:
        """Once entered, stays for the rest of the arming (only a re-arm clears it)."""
        return self in LATCHING_MODES

    @property
    def lands(self) -> bool:
        """The mode's action is a landing, not an RC setpoint."""
        return self in LANDING_MODES


#: The arbiter's modes.  Built from the one vocabulary (``igate.vocab.MODES``), never
#: listed here: a member's name and its value (the string the run log's ``mode``
#: columns carry) are both the vocabulary's name, and the member order is its order.
Mode = _ModeBehaviour("Mode", [(name, name) for name in MODES], module=__name__, qualname="Mode")

#: Highest priority first: the vocabulary's order.
PRIORITY: Final[tuple[Mode, ...]] = tuple(Mode)
SAFETY_MODES: Final[frozenset[Mode]] = frozenset({Mode.BATTERY_FAILSAFE, Mode.LINK_LOST, Mode.VIDEO_STALE})
LATCHING_MODES: Final[frozenset[Mode]] = frozenset({Mode.BATTERY_FAILSAFE, Mode.LINK_LOST})
LANDING_MODES: Final[frozenset[Mode]] = frozenset({Mode.BATTERY_FAILSAFE, Mode.LINK_LOST})
