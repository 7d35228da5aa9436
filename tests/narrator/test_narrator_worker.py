"""The narrator's worker: change detection, drop-oldest queue, deadlines, guard, sink.

All on a ManualClock except where a thread must be given time to run (bounded waits).
"""

from __future__ import annotations

import threading
from typing import Any

import pytest

from igate.clock import ManualClock
from igate.narrator import (
    ROW_COLUMNS,
    BackendError,
    BackendTimeout,
    FactsError,
    Narrator,
    NarratorError,
    template_sentence,
)

SAFETY_S = 20.0  # bounded waits: a failing test fails instead of hanging


class ScriptedBackend:
    """A model backend double: returns a scripted reply or raises; can block on an Event."""

    is_model = True

    def __init__(self, replies: list[Any] | None = None, *, block: bool = False, clock: ManualClock | None = None,
                 advance_s: float = 0.0) -> None:
        self.name = "scripted"
        self.replies = list(replies or [])
        self.calls: list[list[dict[str, str]]] = []
        self.entered = threading.Event()
        self.release = threading.Event()
        self.block = block
        self.clock = clock
        self.advance_s = advance_s
        self.loaded = self.closed = False

    def load(self) -> None:
        self.loaded = True

    def generate(self, messages, *, max_tokens, deadline):
        self.calls.append(messages)
        self.entered.set()
        if self.block:
            assert self.release.wait(SAFETY_S), "test never released the blocked backend"
        if self.clock is not None and self.advance_s:
            self.clock.advance(self.advance_s)
        r = self.replies.pop(0) if self.replies else "The drone hovers."
        if isinstance(r, Exception):
            raise r
        return r

    def close(self) -> None:
        self.closed = True


def _wait(pred, what: str) -> None:
    ev = threading.Event()
    for _ in range(int(SAFETY_S / 0.01)):
        if pred():
            return
        ev.wait(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def test_only_narratable_changes_are_queued(sink, make_facts):
    clock = ManualClock()
    with Narrator(sink=sink, backend="template", clock=clock) as n:
        seq = [
            make_facts(),                                   # first decision: narrated
            make_facts(similarity=0.2, reason="other"),     # similarity/reason only: not
            make_facts(mode="SEARCH", prev_mode="HOVER"),   # mode
            make_facts(mode="SEARCH", authorized=True),     # authorization
            make_facts(mode="SEARCH", authorized=True, gesture="LEFT"),  # gesture
            make_facts(mode="SEARCH", authorized=True, gesture="LEFT", battery_pct=89),  # same band
            make_facts(mode="SEARCH", authorized=True, gesture="LEFT", battery_pct=50),  # crosses 50
            make_facts(mode="SEARCH", authorized=True, gesture="LEFT", battery_pct=50.8),  # within hysteresis
            make_facts(mode="SEARCH", authorized=True, gesture="LEFT", battery_pct=49),  # same band
            make_facts(mode="SEARCH", authorized=True, gesture="LEFT", battery_pct=15),  # 25 and failsafe
        ]
        for f in seq:
            assert n.observe(f) is None  # returns nothing to control
        rows = sink.wait_for(6)
    assert n.stats().observed == 10 and n.stats().enqueued == 6
    assert [r["t_decision"] for r in rows] == [100.0] * 6
    assert rows[-1]["sentence"] == template_sentence(seq[-1])
    assert "battery 15%" in rows[-1]["sentence"]


def test_battery_flicker_at_the_threshold_is_narrated_once(sink, make_facts):
    with Narrator(sink=sink, backend="template", clock=ManualClock(), battery_bands_pct=()) as n:
        for b in (16, 15, 16, 15, 16, 15, 17):  # 17 > 15 + 1 % hysteresis: back up
            n.observe(make_facts(battery_pct=b))
        sink.wait_for(3)
    assert n.stats().enqueued == 3


def test_rows_carry_exactly_the_run_record_columns(tmp_path, make_facts):
    from igate.runlog.schema import columns
    from igate.runlog.writer import TableWriter

    assert set(ROW_COLUMNS) == set(columns("narrator"))
    table = TableWriter(tmp_path / "narrator.csv", "narrator")
    backend = ScriptedBackend(["The drone hovers because the operator is not verified."])
    with Narrator(sink=table.write, backend=backend, clock=ManualClock()) as n:
        n.observe(make_facts())
    table.close()
    assert n.stats().sink_errors == 0 and n.stats().rows == 1
    lines = (tmp_path / "narrator.csv").read_text().splitlines()
    assert len(lines) == 2 and "model" in lines[1] and "operator is not verified" in lines[1]


def test_blocked_backend_never_blocks_the_control_loop(sink, make_facts):
    """10 Hz ticks on a ManualClock while the model is stuck: every tick and RC send completes."""
    clock = ManualClock()
    backend = ScriptedBackend(block=True)
    n = Narrator(sink=sink, backend=backend, clock=clock, queue_size=8, deadline_s=2.0)
    n.observe(make_facts(mode="HOVER"))
    assert backend.entered.wait(SAFETY_S)  # the worker is now stuck inside generate()
    counts = {"ticks": 0, "rc_sent": 0}
    gestures = ["LEFT", "RIGHT"]

    def control_loop() -> None:
        for i in range(300):  # 30 s of 10 Hz ticks
            f = make_facts(t_s=clock.now(), mode="GESTURE", authorized=True, gesture=gestures[i % 2])
            assert n.observe(f) is None
            counts["rc_sent"] += 1  # stands for the RC datagram of this tick
            counts["ticks"] += 1
            clock.advance(0.1)

    t = threading.Thread(target=control_loop, name="fake-control")
    t.start()
    t.join(SAFETY_S)
    assert not t.is_alive(), "observe() blocked the control loop"
    assert counts == {"ticks": 300, "rc_sent": 300}
    st = n.stats()
    assert st.enqueued == 301 and st.queue_drops == 300 - 8 and st.rows == 0
    clock.advance(5.0)  # the stuck call lasts past every queued decision's deadline
    backend.release.set()
    rows = sink.wait_for(9)
    assert n.close(timeout_s=SAFETY_S)
    # The stuck call returned 35 s late: its sentence is discarded; the 8 queued decisions
    # had all passed their deadline in the queue, so none was sent to the model.
    assert len(backend.calls) == 1
    assert all(r["source"] == "template" and r["timed_out"] for r in rows)
    assert rows[0]["guard_reason"] == "timeout: the backend returned after the deadline"
    assert all("queued" in r["guard_reason"] for r in rows[1:])
    assert rows[-1]["queue_drops"] == 292 and n.stats().timeouts == 9
    # The queue kept the newest decisions: the last one logged is the last tick's.
    assert rows[-1]["t_decision"] == pytest.approx(1000.0 + 29.9)


def test_deadline_during_generation_logs_the_template(sink, make_facts):
    clock = ManualClock()
    backend = ScriptedBackend([BackendTimeout("took too long", partial_text="The dro")], clock=clock, advance_s=2.5)
    with Narrator(sink=sink, backend=backend, clock=clock, deadline_s=2.0) as n:
        f = make_facts()
        n.observe(f)
        (row,) = sink.wait_for(1)
    assert row["timed_out"] is True and row["source"] == "template"
    assert row["sentence"] == template_sentence(f)
    assert row["latency_ms"] == pytest.approx(2500.0)
    assert row["t_logged"] == pytest.approx(1002.5)
    assert n.stats().timeouts == 1


def test_guard_rejection_and_backend_errors_are_logged_and_counted(sink, make_facts):
    replies = [
        "Battery low at 94%.",               # false: rejected
        BackendError("HTTP 503"),            # failure
        RuntimeError("bug in a backend"),    # unexpected: still contained
        "The drone is searching.",           # true
    ]
    backend = ScriptedBackend(replies)
    with Narrator(sink=sink, backend=backend, clock=ManualClock()) as n:
        for mode in ("HOVER", "FACE_FOLLOW", "HOVER", "SEARCH"):
            n.observe(make_facts(mode=mode, authorized=mode == "FACE_FOLLOW", battery_pct=94))
            sink.wait_for(len(backend.calls))
        rows = sink.wait_for(4)
    assert [r["source"] for r in rows] == ["template", "template", "template", "model"]
    assert rows[0]["guard_rejected"] and rows[0]["guard_reason"].startswith("low_battery_claim")
    assert "'Battery low at 94%.'" in rows[0]["guard_reason"]
    assert rows[1]["guard_reason"] == "backend_error: HTTP 503"
    assert rows[2]["guard_reason"].startswith("backend_error: RuntimeError")
    assert rows[3]["sentence"] == "The drone is searching." and not rows[3]["guard_rejected"]
    st = n.stats()
    assert (st.guard_rejections, st.backend_errors, st.model_sentences) == (1, 2, 1)
    assert backend.loaded and backend.closed


def test_a_failing_sink_is_counted_not_raised(make_facts):
    def bad_sink(row):
        raise OSError("disk full")

    with Narrator(sink=bad_sink, backend="template", clock=ManualClock()) as n:
        n.observe(make_facts())
        n.observe(make_facts(mode="SEARCH"))
        _wait(lambda: n.stats().sink_errors == 2, "two sink errors")
    assert n.stats().rows == 2


def test_close_logs_what_is_queued_without_the_model(sink, make_facts):
    clock = ManualClock()
    backend = ScriptedBackend(block=True)
    n = Narrator(sink=sink, backend=backend, clock=clock, deadline_s=100.0)
    n.observe(make_facts())
    assert backend.entered.wait(SAFETY_S)
    n.observe(make_facts(mode="SEARCH"))
    n.observe(make_facts(mode="FACE_FOLLOW"))
    closer = threading.Thread(target=n.close, kwargs={"timeout_s": SAFETY_S})
    closer.start()
    backend.release.set()
    closer.join(SAFETY_S)
    rows = sink.wait_for(3)
    assert rows[0]["source"] == "model"
    assert [r["guard_reason"] for r in rows[1:]] == ["shutdown: not sent to the model"] * 2
    assert len(backend.calls) == 1
    n.observe(make_facts(mode="HOVER", authorized=True))  # after close: ignored, no error
    assert n.stats().rows == 3


def test_bad_arguments_are_typed_errors(sink):
    with pytest.raises(FactsError, match="DecisionFacts"):
        Narrator(sink=sink, start=False).observe({"mode": "HOVER"})  # type: ignore[arg-type]
    with pytest.raises(NarratorError, match="sink"):
        Narrator(sink=None, start=False)  # type: ignore[arg-type]
    with pytest.raises(NarratorError, match="queue_size"):
        Narrator(sink=sink, queue_size=0, start=False)
    with pytest.raises(NarratorError, match="backend"):
        Narrator(sink=sink, backend="gpt5", start=False)


def test_from_config(sink, make_facts):
    from igate.config import load_config

    cfg = load_config(overrides=["narrator.queue_size=3", "narrator.deadline_s=0.5"])
    with Narrator.from_config(cfg, sink=sink, clock=ManualClock()) as n:
        assert n.backend_name == "template"
        n.observe(make_facts())
        sink.wait_for(1)
