"""igate.narrator — the reason-only narrator: one sentence per state change, never an actuator.

Control builds a :class:`DecisionFacts` per decision and calls
:meth:`Narrator.observe`, which returns ``None`` and never waits.  One worker
thread owns the backend (template, embedded SmolLM2, any ``gguf:PATH`` or an
``openai:URL`` endpoint), a fact guard checks every model sentence, and rows go to
the sink (the run directory's ``narrator`` table).  Nothing here imports
``igate.control`` or ``igate.drone``.
"""

from igate.narrator.backend import (
    Deadline,
    NarratorBackend,
    TemplateBackend,
    make_backend,
    parse_backend_spec,
)
from igate.narrator.errors import (
    BackendError,
    BackendSpecError,
    BackendTimeout,
    FactsError,
    ModelUnavailable,
    NarratorError,
)
from igate.narrator.facts import MODES, DecisionFacts
from igate.narrator.guard import GuardVerdict, check_sentence
from igate.narrator.template import template_sentence
from igate.narrator.worker import ROW_COLUMNS, Narrator, NarratorStats

__all__ = [
    "BackendError", "BackendSpecError", "BackendTimeout", "Deadline", "DecisionFacts",
    "FactsError", "GuardVerdict", "MODES", "ModelUnavailable", "Narrator", "NarratorBackend",
    "NarratorError", "NarratorStats", "ROW_COLUMNS", "TemplateBackend", "check_sentence",
    "make_backend", "parse_backend_spec", "template_sentence",
]
