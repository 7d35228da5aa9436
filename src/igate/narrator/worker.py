"""The narrator: one worker thread owns the model; control only calls :meth:`Narrator.observe`.

Off the actuation path by construction:

- ``observe(facts)`` returns ``None`` and never waits: it compares the facts with
  the last narrated state under a lock held for a few deque operations, and
  enqueues only a *narratable change* — mode, authorization, gesture label, or the
  battery crossing a band (the failsafe threshold and ``battery_bands_pct``,
  downward at once, upward only past ``threshold + battery_hysteresis_pct`` so a
  reading flickering 15/16 % is narrated once).  Similarity and reason changes alone
  are not narrated;
- the queue is bounded and drops the **oldest** decision when full (counted): a
  late sentence about an old decision is worth less than one about the newest;
- the single worker thread loads the backend and runs every generation; the
  deadline (``deadline_s`` after ``observe``) cancels generation — a decision that
  waited past it in the queue is not sent to the model at all — and the template
  sentence is logged instead (counted as a timeout).  A backend that ignores the
  deadline delays only the worker; control never waits for it;
- with ``constrained`` (the default) and a backend that supports it, the model
  may only choose among true phrasings (:mod:`igate.narrator.phrasing`: a GBNF
  grammar in llama.cpp, a JSON schema on OpenAI-compatible endpoints); a reply
  outside them is rejected (``constraint: ...``);
- every model sentence passes the fact guard or is replaced by the template
  (the rejected text and the reason go to ``guard_reason``);
- rows go to the ``sink`` given at construction (the run directory's
  ``narrator`` table); a failing sink is counted and logged, never raised.

The package imports nothing from ``igate.control`` or ``igate.drone`` (a test walks
the import graph), and control reads none of its output.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from igate.clock import SYSTEM_CLOCK, Clock
from igate.config import Config
from igate.narrator.backend import Deadline, NarratorBackend, TemplateBackend, make_backend
from igate.narrator.errors import BackendError, BackendTimeout, FactsError, NarratorError
from igate.narrator.facts import DecisionFacts
from igate.narrator.guard import check_sentence
from igate.narrator.phrasing import phrasebook
from igate.narrator.prompt import build_messages, clean_reply
from igate.narrator.template import template_sentence

log = logging.getLogger("igate.narrator")

Sink = Callable[[dict[str, Any]], None]

#: Rows hold exactly the run record's narrator columns (igate.runlog.schema).
ROW_COLUMNS = (
    "t_decision", "t_logged", "backend", "source", "sentence", "latency_ms",
    "timed_out", "guard_rejected", "guard_reason", "queue_drops",
)
_MAX_REASON_CHARS = 400


@dataclass(frozen=True)
class NarratorStats:
    observed: int  # observe() calls
    enqueued: int  # narratable changes queued
    queue_drops: int  # oldest decisions dropped from a full queue
    rows: int  # rows handed to the sink
    model_sentences: int  # rows whose sentence came from the model
    timeouts: int  # deadline reached (in the queue or during generation)
    guard_rejections: int
    backend_errors: int
    sink_errors: int
    backend: str  # the backend in use (``template`` after a fallback)
    fallback_reason: str  # why the requested model is not used ('' if it is)


@dataclass(frozen=True)
class _Item:
    facts: DecisionFacts
    t_observed_s: float


class Narrator:
    """Explains state changes in one sentence each; can never act.

    Use as a context manager or call :meth:`close`.  Construction starts the worker.
    """

    def __init__(
        self,
        *,
        sink: Sink,
        backend: NarratorBackend | str = "template",
        clock: Clock = SYSTEM_CLOCK,
        queue_size: int = 8,
        deadline_s: float = 2.0,
        max_tokens: int = 48,
        battery_bands_pct: Sequence[float] = (50.0, 25.0),
        battery_hysteresis_pct: float = 1.0,
        constrained: bool = True,
        start: bool = True,
    ) -> None:
        if not callable(sink):
            raise NarratorError(f"Narrator: sink {sink!r} is not callable; expected sink(row: dict)")
        if int(queue_size) < 1:
            raise NarratorError(f"Narrator: queue_size {queue_size!r}; expected an integer >= 1")
        if not deadline_s > 0:
            raise NarratorError(f"Narrator: deadline_s {deadline_s!r}; expected a number > 0")
        if int(max_tokens) < 1:
            raise NarratorError(f"Narrator: max_tokens {max_tokens!r}; expected an integer >= 1")
        self._sink = sink
        self._backend: NarratorBackend = make_backend(backend) if isinstance(backend, str) else backend
        self._requested_backend = self._backend.name
        self._clock = clock
        self._queue_size = int(queue_size)
        self._deadline_s = float(deadline_s)
        self._max_tokens = int(max_tokens)
        self._bands = tuple(sorted((float(b) for b in battery_bands_pct), reverse=True))
        self._hyst = float(battery_hysteresis_pct)
        self._constrained = bool(constrained)

        self._cond = threading.Condition(threading.Lock())
        self._queue: deque[_Item] = deque()
        self._stopping = False
        self._last_key: tuple[Any, ...] | None = None
        self._band: int | None = None
        self._counts = dict.fromkeys(
            ("observed", "enqueued", "queue_drops", "rows", "model_sentences", "timeouts",
             "guard_rejections", "backend_errors", "sink_errors"),
            0,
        )
        self._fallback_reason = ""
        self._sink_error_logged = False
        self._thread: threading.Thread | None = None
        if start:
            self.start()

    @classmethod
    def from_config(cls, cfg: Config, *, sink: Sink, clock: Clock = SYSTEM_CLOCK, **kw: Any) -> "Narrator":
        """From a :class:`igate.config.Config` (its ``narrator`` section)."""
        n = cfg.narrator
        backend = make_backend(
            n.backend, n_threads=n.n_threads, model_sha256=n.model_sha256, openai_model=n.openai_model
        )
        return cls(
            sink=sink, backend=backend, clock=clock, queue_size=n.queue_size,
            deadline_s=n.deadline_s, max_tokens=n.max_tokens,
            constrained=n.constrained, **kw,
        )

    # ------------------------------------------------------------------ control side

    def observe(self, facts: DecisionFacts) -> None:
        """Queue ``facts`` if they change the narrated state.  Returns None; never waits."""
        if not isinstance(facts, DecisionFacts):
            raise FactsError(
                f"Narrator.observe: {type(facts).__name__} given; expected igate.narrator.DecisionFacts"
            )
        t_now = self._clock.now()
        with self._cond:
            self._counts["observed"] += 1
            key = (facts.mode, facts.authorized, facts.gesture, self._battery_band(facts))
            if key == self._last_key or self._stopping:
                return None
            self._last_key = key
            if len(self._queue) >= self._queue_size:
                self._queue.popleft()
                self._counts["queue_drops"] += 1
            self._queue.append(_Item(facts, t_now))
            self._counts["enqueued"] += 1
            self._cond.notify()
        return None

    def _battery_band(self, f: DecisionFacts) -> int | None:
        """How many thresholds the battery is at or below, with upward hysteresis."""
        if f.battery_pct is None:
            return self._band
        thresholds = sorted(set(self._bands) | {f.failsafe_pct}, reverse=True)
        down = sum(1 for t in thresholds if f.battery_pct <= t)
        if self._band is None or down > self._band:
            self._band = down
        else:
            up = sum(1 for t in thresholds if f.battery_pct <= t + self._hyst)
            if up < self._band:
                self._band = up
        return self._band

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> None:
        if self._thread is not None:
            return
        self._thread = threading.Thread(target=self._run, name="igate-narrator", daemon=True)
        self._thread.start()

    def close(self, *, timeout_s: float = 5.0) -> bool:
        """Stop after logging what is queued (template only).  True if the worker ended."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        if self._thread is None:
            return True
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.warning("narrator worker still busy after %.1f s (a blocked backend); leaving it", timeout_s)
            return False
        return True

    def __enter__(self) -> "Narrator":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def stats(self) -> NarratorStats:
        with self._cond:
            return NarratorStats(
                **self._counts, backend=self._backend.name, fallback_reason=self._fallback_reason
            )

    @property
    def backend_name(self) -> str:
        return self._backend.name

    # ------------------------------------------------------------------ worker side

    def _run(self) -> None:
        self._load_backend()
        try:
            while True:
                with self._cond:
                    while not self._queue and not self._stopping:
                        self._cond.wait()
                    if not self._queue:
                        break
                    item = self._queue.popleft()
                    stopping = self._stopping
                try:
                    self._narrate(item, use_model=not stopping)
                except Exception:  # never let one decision end narration
                    log.exception("narrator: unexpected error while narrating; continuing")
        finally:
            try:
                self._backend.close()
            except Exception:
                log.exception("narrator: backend close failed")

    def _load_backend(self) -> None:
        try:
            self._backend.load()
        except Exception as e:
            reason = str(e) or type(e).__name__
            # Logged once: every later row simply says backend=template.
            log.warning("narrator: %s unavailable, using the template: %s", self._requested_backend, reason)
            try:
                self._backend.close()
            except Exception:
                pass
            with self._cond:
                self._backend = TemplateBackend()
                self._fallback_reason = f"{self._requested_backend}: {reason}"

    def _narrate(self, item: _Item, *, use_model: bool) -> None:
        f = item.facts
        template = template_sentence(f)
        row: dict[str, Any] = {
            "t_decision": f.t_s,
            "backend": self._backend.name,
            "source": "template",
            "sentence": template,
            "latency_ms": None,
            "timed_out": False,
            "guard_rejected": False,
            "guard_reason": "",
        }
        if self._backend.is_model and use_model:
            self._generate_into(row, item)
        elif self._backend.is_model:
            row["guard_reason"] = "shutdown: not sent to the model"
        with self._cond:
            row["queue_drops"] = self._counts["queue_drops"]
            if row["source"] == "model":
                self._counts["model_sentences"] += 1
            self._counts["rows"] += 1
        row["t_logged"] = self._clock.now()
        try:
            self._sink(row)
        except Exception as e:
            with self._cond:
                self._counts["sink_errors"] += 1
            if not self._sink_error_logged:
                self._sink_error_logged = True
                log.warning("narrator: the sink failed (%s); later failures are only counted", e)

    def _count(self, name: str) -> None:
        with self._cond:
            self._counts[name] += 1

    def _generate_into(self, row: dict[str, Any], item: _Item) -> None:
        deadline = Deadline(self._clock, item.t_observed_s + self._deadline_s)
        if deadline.expired():
            row["timed_out"] = True
            row["guard_reason"] = "timeout: the deadline passed while the decision was queued"
            self._count("timeouts")
            return
        t0 = self._clock.now()
        book = None
        if self._constrained and getattr(self._backend, "supports_constraint", False):
            book = phrasebook(item.facts)
        extra: dict[str, Any] = {} if book is None else {"constraint": book}
        max_tokens = self._max_tokens
        if book is not None:
            # The grammar bounds the length; a token is at least one character, so this
            # cap can never cut a phrasing short (the deadline still bounds the time).
            max_tokens = max(max_tokens, book.max_chars() + 8)
        try:
            raw = self._backend.generate(
                build_messages(item.facts), max_tokens=max_tokens, deadline=deadline, **extra
            )
        except BackendTimeout as e:
            row["latency_ms"] = (self._clock.now() - t0) * 1000.0
            row["timed_out"] = True
            row["guard_reason"] = _clip(f"timeout: {e}")
            self._count("timeouts")
            return
        except BackendError as e:
            row["latency_ms"] = (self._clock.now() - t0) * 1000.0
            row["guard_reason"] = _clip(f"backend_error: {e}")
            self._count("backend_errors")
            return
        except Exception as e:  # a backend bug must not end narration
            row["latency_ms"] = (self._clock.now() - t0) * 1000.0
            row["guard_reason"] = _clip(f"backend_error: {type(e).__name__}: {e}")
            self._count("backend_errors")
            return
        row["latency_ms"] = (self._clock.now() - t0) * 1000.0
        if deadline.expired():
            # The backend ignored the deadline; its late sentence is not logged.
            row["timed_out"] = True
            row["guard_reason"] = "timeout: the backend returned after the deadline"
            self._count("timeouts")
            return
        if book is not None:
            chosen = book.parse(raw)
            if chosen is None:
                row["guard_rejected"] = True
                row["guard_reason"] = _clip(f"constraint: the reply is not one of the offered phrasings; rejected: {raw!r}")
                self._count("guard_rejections")
                return
            sentence = chosen
        else:
            sentence = clean_reply(raw)
        verdict = check_sentence(sentence, item.facts)
        if verdict:
            row["source"] = "model"
            row["sentence"] = sentence
            return
        row["guard_rejected"] = True
        row["guard_reason"] = _clip(f"{verdict.reason}; rejected: {sentence!r}")
        self._count("guard_rejections")


def _clip(text: str) -> str:
    return text if len(text) <= _MAX_REASON_CHARS else text[: _MAX_REASON_CHARS - 3] + "..."
