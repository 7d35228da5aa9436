"""The fixed metric registry: every figure IGate reports or audits, defined once.

A *metric* maps a run (one :class:`RunView`) and a :class:`Filter` to a list of
numeric samples; a *statistic* reduces the samples pooled over all given runs to
one figure.  Claims files (``igate audit``) and the report both go through
:func:`figure`, so a number in the report and the same number in a claim cannot be
computed two ways.  Claims name metrics, filters and statistics from the tables
below; they never carry code.

Definitions (documented contract; the tests pin them with hand-computed numbers):

- **Frames** are deduplicated by ``seq`` (first occurrence kept) before anything
  else; duplicates are counted in :attr:`RunView.duplicate_frames`.
- **Throttled stages** contribute a sample only where they ran: ``hand_ms`` on
  frames with ``hands_ran``; ``face_ms`` with ``faces_ran``; ``rule_ms``/``svm_ms``/
  ``embed_ms``/``similarity`` where the cell is filled.
- **Percentiles** are linear interpolation between order statistics (numpy's
  default): ``p95`` of n sorted samples is at fractional index ``0.95 * (n - 1)``.
- **Time column** of each table (used by ``window``, ``trial``, ``airborne``,
  ``mode``): telemetry/frames ``t_rx``, decisions ``t``, commands ``t_sent``,
  trials ``t_start``, narrator ``t_decision``, events ``t``.
- **Mode in force** for a row: decisions use their own ``mode``; a frame uses the
  decision made from it (same ``seq``, ``source == frame``) if there is one, else
  the latest decision at or before its ``t_consume``; other tables the latest
  decision at or before their time column.
- **Airborne intervals** come from the command log: a ``takeoff`` SDK command whose
  outcome is ``ok`` or ``decided_from_state`` starts one at ``t_reply`` (``t_sent``
  if no reply time); the next ``land`` or ``emergency`` SDK command ends it at
  ``t_sent`` whatever its outcome (conservative: a failed land does not extend the
  proven airborne time); an unclosed interval ends at the last time in the run.
- **Trial validity**: a ``flight`` trial is valid iff ``t_end > t_start``, the
  window lies inside one airborne interval, and the telemetry has at least one
  sample in the window with every such sample at ``height_cm >=
  link.takeoff_done_height_cm`` (manifest config; 20 cm by default).  Other kinds
  need only a well-formed window.  An invalid trial is *excluded* with a reason.
- **Trial pass**: a valid trial with an expected transition ``A->B`` passes iff a
  decision with ``prev_mode == A`` and ``mode == B`` has ``t`` in
  ``[t_start, t_end]`` (``*`` matches any mode); trials without an expected
  transition (cued holds) and invalid trials give no pass/fail sample.
- **Stream fps** (per run): over deduplicated frames sorted by ``t_rx``, frames
  received in ``(t_first, t_last]`` = Σ ``1 + dropped_before`` over every frame
  after the first, divided by ``t_last - t_first``.  A frame overwritten in the
  buffer was still received.
- **fps–battery correlation** (pooled over runs): each run is cut into windows of
  ``window_s`` (default 10 s) from its first frame; every *complete* window with
  at least one telemetry sample gives one point (frames received in the window /
  ``window_s``, counting ``1 + dropped_before`` per frame with ``t_rx`` in
  ``[a, b)``; mean ``battery_pct`` of telemetry in ``[a, b)``).  The figure is the
  Pearson r over all points of all runs.
- **Search coverage** (per SEARCH episode): an episode is a maximal run of
  consecutive decisions in SEARCH, from its first decision's ``t`` to the ``t`` of
  the first later non-SEARCH decision (or its own last decision); the telemetry
  yaw (signed, -180..180) with ``t_rx`` in that span is unwrapped and the
  coverage is ``max - min`` of the unwrapped yaw (0 with fewer than 2 samples).
  Filters select episodes by their first decision.

Extending: add a :class:`Metric` in the family module it belongs to (see :func:`register`).

Package layout: ``view`` (RunView and the derived views), ``filters`` (the filter language),
``registry`` (statistics, Metric, register/figure), and one module per metric family
(``timing``, ``decisions``, ``narrator``, ``ground_truth``), registered on import here.
"""

from __future__ import annotations

from igate.analysis.metrics.view import (  # noqa: F401
    DEFAULT_FPS_WINDOW_S, DEFAULT_TAKEOFF_DONE_HEIGHT_CM, GESTURES, MODES, TIME_COLUMN,
    Episode, Interval, MetricError, RunView, TrialOutcome,
)
from igate.analysis.metrics.filters import FILTER_KEYS, Filter  # noqa: F401
from igate.analysis.metrics.registry import (  # noqa: F401
    METRICS, STATISTICS, Metric, figure, get_metric, reduce, register, resolve_params, samples,
)
from igate.analysis.metrics import timing, decisions, narrator, ground_truth  # noqa: F401,E402  (register)
from igate.analysis.metrics.timing import fps_battery_points, pearson_r  # noqa: F401
from igate.analysis.metrics.ground_truth import DEMO_METRICS, EmulatorLogMissing, emulator_rows  # noqa: F401
