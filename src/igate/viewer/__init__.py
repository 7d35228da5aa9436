"""igate.viewer -- seeing a flight: Rerun recordings of runs (optional extra ``.[viewer]``).

Modules:
  rerun_log   RerunLog: the one mapping from IGate's records (frames, hands, faces, decisions,
              RC, telemetry, trials, H.264 access units) to Rerun entities and timelines
  export      export_run(): a run directory -> ``.rrd`` (``igate view RUN``)
  sink        RerunSink: the same mapping fed from the flight off the control loop (a queue and
              one thread; the loop only enqueues)

A recording holds face video and similarity scores: it is biometric data, written only when
the user asks for it by name (``igate view``, ``--rerun PATH``), and marked as such.
``rerun-sdk`` is imported only here, lazily, so the core never needs it; Rerun's own
analytics are switched off before it is imported (``RERUN_ANALYTICS=false``).
"""

from __future__ import annotations

import os
from typing import Any

from igate.errors import UserError


class ViewerUnavailable(UserError):
    """``rerun-sdk`` is not installed (it is the optional ``viewer`` extra)."""


def import_rerun() -> Any:
    """``import rerun`` with its analytics off, or a one-line error naming the extra."""
    os.environ.setdefault("RERUN_ANALYTICS", "false")
    try:
        import rerun as rr
    except ImportError:
        raise ViewerUnavailable(
            "the Rerun viewer is an optional extra: python -m pip install -e \".[viewer]\" "
            "(rerun-sdk, ~200 MB, offline)") from None
    return rr
