"""Build the narrator corpus: real decision facts from run directories, and each model's sentences.

Not a test (pytest does not collect it).  Usage, from the worktree root:

    PYTHONPATH=src python tests/narrator/data/make_corpus.py facts RUN_DIR... > facts.jsonl
    PYTHONPATH=src python tests/narrator/data/make_corpus.py generate facts.jsonl MODEL=SPEC... > raw.jsonl
    PYTHONPATH=src python tests/narrator/data/make_corpus.py score corpus.jsonl   # after labelling
    PYTHONPATH=src python tests/narrator/data/make_corpus.py latency facts.jsonl embedded 20

``facts`` replays each run's ``decisions`` table (joined with ``frames.similarity``
by ``seq``, carried forward as the gate's last score) through the narrator's own
narratable-change filter, and keeps distinct decisions.  ``generate`` runs every
model on every decision twice, free text and constrained (the phrasebook grammar),
interleaved per decision so load affects all conditions alike, with a 60 s
generation cap (the latency is measured, not cut at the 2 s deadline) and records
the raw reply, the cleaned sentence and the latency.  The guard's verdict is *not*
written: labels are given by hand (see README.md) before the guard is run.
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path

from igate.clock import SystemClock
from igate.narrator import DecisionFacts, Deadline, Narrator
from igate.narrator.backend import make_backend
from igate.narrator.errors import BackendTimeout
from igate.narrator.phrasing import phrasebook
from igate.narrator.prompt import build_messages, clean_reply


CAP_S = 60.0  # per generation: long enough to measure, short enough to finish


def _float(x: str):
    return None if x in ("", "None", "nan") else float(x)


def facts_from_run(run: Path) -> list[dict]:
    sims: dict[str, float | None] = {}
    with open(run / "frames.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            sims[r["seq"]] = _float(r.get("similarity", ""))
    captured: list[DecisionFacts] = []

    class _Capture(Narrator):  # the narrator's own change filter, without a worker
        def __init__(self) -> None:
            super().__init__(sink=lambda row: None, backend="template", start=False)

    filt = _Capture()
    last_sim = None
    out = []
    with open(run / "decisions.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            s = sims.get(r["seq"])
            if s is not None:
                last_sim = s
            f = DecisionFacts.from_mapping({
                "t_s": float(r["t"]), "mode": r["mode"], "prev_mode": r["prev_mode"] or None,
                "reason": r["reason"], "authorized": r["authorized"] in ("1", "True", "true"),
                "similarity": None if last_sim is None else round(last_sim, 3),
                "gesture": r["gesture"], "battery_pct": _float(r["battery_pct"]),
                "failsafe_pct": float(r["failsafe_threshold_pct"]),
            })
            before = filt.stats().enqueued
            filt.observe(f)
            if filt.stats().enqueued > before:
                out.append(f)
    return [dict(f.to_dict(), run=run.name) for f in out]


def cmd_facts(runs: list[str]) -> None:
    seen = set()
    for run in runs:
        for d in facts_from_run(Path(run)):
            key = tuple((k, v) for k, v in d.items() if k not in ("t_s", "run"))
            if key in seen:
                continue
            seen.add(key)
            print(json.dumps(d))


def cmd_generate(facts_file: str, models: list[str]) -> None:
    rows = [json.loads(line) for line in open(facts_file)]
    shard = [m for m in models if m.startswith("shard=")]  # shard=K/N: every N-th decision from K
    start = [int(m.split("=")[1]) for m in models if m.startswith("from=")]  # resume at decision K
    models = [m for m in models if not m.startswith(("shard=", "from="))]
    k, n = (int(x) for x in shard[0].split("=")[1].split("/")) if shard else (0, 1)
    backends = {}
    for m in models:
        name, spec = m.split("=", 1)
        b = make_backend(spec)
        b.load()
        backends[name] = b
    clock = SystemClock()
    with open("/proc/loadavg") as fh:
        print(json.dumps({"meta": "start", "loadavg": fh.read().split()[:3]}), file=sys.stderr)
    for i, d in enumerate(rows):
        if i % n != k or (start and i < start[0]):
            continue
        f = DecisionFacts.from_mapping({k: v for k, v in d.items() if k != "run"})
        for name, b in backends.items():
            for condition in ("free", "constrained"):
                book = phrasebook(f) if condition == "constrained" else None
                kw = {} if book is None else {"constraint": book}
                t0 = time.perf_counter()
                timed_out = False
                try:
                    raw = b.generate(build_messages(f), max_tokens=48 if book is None else max(48, book.max_chars() + 8),
                                     deadline=Deadline(clock, clock.now() + CAP_S), **kw)
                except BackendTimeout as e:  # counted, not a sentence (the narrator logs the template)
                    raw, timed_out = e.partial_text, True
                ms = (time.perf_counter() - t0) * 1000.0
                sentence = clean_reply(raw) if book is None else (book.parse(raw) or clean_reply(raw))
                print(json.dumps({"id": f"{i:03d}-{name}-{condition}", "facts_id": i, "model": name,
                                  "condition": condition, "facts": d, "raw": raw, "sentence": sentence,
                                  "latency_ms": round(ms, 1), "timed_out": timed_out}), flush=True)
    with open("/proc/loadavg") as fh:
        print(json.dumps({"meta": "end", "loadavg": fh.read().split()[:3]}), file=sys.stderr)


def cmd_latency(facts_file: str, spec: str, repeats: int) -> None:
    """One model, one process: free vs grammar vs JSON schema, interleaved per decision."""
    import statistics

    rows = [json.loads(line) for line in open(facts_file)]
    b = make_backend(spec)
    b.load()
    clock = SystemClock()
    with open("/proc/loadavg") as fh:
        load0 = fh.read().split()[:3]
    times: dict[str, list[float]] = {"free": [], "grammar": [], "json_schema": []}
    for d in rows[: max(1, repeats)]:
        f = DecisionFacts.from_mapping({k: v for k, v in d.items() if k != "run"})
        book = phrasebook(f)
        for cond in times:
            t0 = time.perf_counter()
            msgs = build_messages(f)
            if cond == "free":
                b.generate(msgs, max_tokens=48, deadline=Deadline(clock, clock.now() + CAP_S))
            elif cond == "grammar":
                b.generate(msgs, max_tokens=max(48, book.max_chars() + 8),
                           deadline=Deadline(clock, clock.now() + CAP_S), constraint=book)
            else:  # what an OpenAI-compatible llama-server does with response_format
                _json_schema_generate(b, msgs, book)
            times[cond].append((time.perf_counter() - t0) * 1000.0)
    with open("/proc/loadavg") as fh:
        load1 = fh.read().split()[:3]
    print(f"loadavg before {load0}, after {load1}; n={len(times['free'])} decisions")
    base = statistics.median(times["free"])
    for cond, xs in times.items():
        xs = sorted(xs)
        p95 = xs[min(len(xs) - 1, int(round(0.95 * (len(xs) - 1))))]
        med = statistics.median(xs)
        print(f"| {cond} | {med:.0f} | {p95:.0f} | {100 * sum(x <= 2000 for x in xs) / len(xs):.0f}% | {med / base:.2f} |")


def _json_schema_generate(b, msgs, book) -> str:
    out: list[str] = []

    def cb(chunk):
        if isinstance(chunk, dict):
            for c in chunk.get("choices") or ():
                piece = (c.get("delta") or {}).get("content")
                if piece:
                    out.append(piece)
        return False

    b._server.handle_chat_completions(
        {"messages": msgs, "max_tokens": 256, "temperature": 0.0, "stream": True,
         "response_format": book.response_format()}, cb)
    text = "".join(out)
    assert book.parse(text) is not None, text
    return text


def score(rows: list[dict], *, deadline_ms: float = 2000.0) -> dict[tuple[str, str], dict]:
    """Per (model, condition): the guard against the hand labels, and latency."""
    import statistics

    from igate.narrator import check_sentence

    out: dict[tuple[str, str], dict] = {}
    for key in sorted({(r["model"], r["condition"]) for r in rows}):
        sub = [r for r in rows if (r["model"], r["condition"]) == key]
        kept_correct = kept_wrong = n_correct = n_wrong = 0
        for r in sub:
            f = DecisionFacts.from_mapping({k: v for k, v in r["facts"].items() if k != "run"})
            kept = bool(check_sentence(r["sentence"], f))
            if r["label"] == "correct":
                n_correct += 1
                kept_correct += kept
            else:
                n_wrong += 1
                kept_wrong += kept
        lat = sorted(r["latency_ms"] for r in sub)
        p95 = lat[min(len(lat) - 1, int(round(0.95 * (len(lat) - 1))))]
        out[key] = {
            "n": len(sub), "correct": n_correct, "wrong": n_wrong,
            "hallucinated_kept": kept_wrong, "correct_kept": kept_correct,
            "correct_kept_frac": (kept_correct / n_correct) if n_correct else None,
            "latency_median_ms": statistics.median(lat), "latency_p95_ms": p95,
            "within_deadline_frac": sum(x <= deadline_ms for x in lat) / len(lat),
            # what a user's log would show: model sentences that are both kept and correct
            "logged_model_frac": kept_correct / len(sub),
        }
    return out


def cmd_score(corpus: str) -> None:
    rows = [json.loads(line) for line in open(corpus) if line.strip()]
    print("| model | condition | n | labelled correct | hallucinated kept | correct kept | "
          "latency median / p95 (ms) | within 2 s |")
    print("|---|---|---|---|---|---|---|---|")
    for (model, cond), m in score(rows).items():
        frac = "—" if m["correct_kept_frac"] is None else f"{m['correct_kept']}/{m['correct']} ({100 * m['correct_kept_frac']:.0f}%)"
        print(f"| {model} | {cond} | {m['n']} | {m['correct']} | {m['hallucinated_kept']}/{m['wrong']} | {frac} | "
              f"{m['latency_median_ms']:.0f} / {m['latency_p95_ms']:.0f} | {100 * m['within_deadline_frac']:.0f}% |")


if __name__ == "__main__":
    if len(sys.argv) >= 4 and sys.argv[1] == "latency":
        cmd_latency(sys.argv[2], sys.argv[3], int(sys.argv[4]) if len(sys.argv) > 4 else 20)
        sys.exit(0)
    if len(sys.argv) < 3 or sys.argv[1] not in ("facts", "generate", "score"):
        sys.exit("usage: make_corpus.py facts RUN_DIR... | generate FACTS.jsonl NAME=SPEC... | score CORPUS.jsonl")
    if sys.argv[1] == "facts":
        cmd_facts(sys.argv[2:])
    elif sys.argv[1] == "generate":
        cmd_generate(sys.argv[2], sys.argv[3:])
    else:
        cmd_score(sys.argv[2])
