"""The demo under pressure: ``igate demo --speed 2`` and ``igate demo`` beside a CPU hog (not a test).

Each condition is one ``igate demo`` child process (its audit decides: exit 0 = every
claim of the shipped ``demo`` claims passes); the hog is ``python -c "while True: pass"``,
started before the demo and killed after it (this process's own child, by pid).  Records
per condition: exit status, wall time, the claims passed / total (from the audit's
output), the embedder the manifest names, its job times from the run log, and the load
average before and after.  ``--backend dlib`` runs the same conditions on dlib-bin;
``--backend onnx,dlib`` runs each condition on both, alternating (``--repeat N`` times).

    python -m bench.demo_load [--quick] [--conditions speed2,hog,...] [--backend onnx|dlib|onnx,dlib]
                              [--repeat N] [--runs-dir DIR] [--json-out PATH]

Conditions: ``speed2`` (``--speed 2``), ``hog`` (speed 1 beside one hog), ``plain``
(speed 1, nothing added).  ``--quick`` runs ``speed2`` only.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench._common import host_info, write_json

CONDITIONS = {"speed2": (["--speed", "2"], False), "hog": ([], True), "plain": ([], False)}
_CLAIM = re.compile(r"^\s*(PASS|FAIL) ([A-Za-z0-9_.-]+):", re.M)  # the audit's claim lines (not "PASS: igate check")


def _claims(text: str) -> dict[str, Any]:
    marks = _CLAIM.findall(text)
    return {"passed": sum(1 for m in marks if m[0] == "PASS"), "total": len(marks),
            "failed": [m[1] for m in marks if m[0] == "FAIL"]}


def _embed_figures(run_dir: Path | None) -> dict[str, Any]:
    if run_dir is None:
        return {}
    try:
        from igate.runlog import load_run

        run = load_run(run_dir)
    except Exception as e:  # a broken run is reported, not raised
        return {"error": repr(e)}
    embeds = run.tables.get("embeds", [])
    jobs = sorted({(r.get("t_apply"), r.get("compute_ms")) for r in embeds if r.get("compute_ms") is not None})
    ms = [j[1] for j in jobs]
    return {"embedder": run.manifest.get("embedder"), "scores": len(embeds),
            "job_ms_median": round(float(np.median(ms)), 1) if ms else None,
            "job_ms_p95": round(float(np.percentile(ms, 95)), 1) if ms else None,
            "summary_embedder": (run.summary or {}).get("embedder")}


def run_condition(name: str, *, backend: str, out_root: Path, timeout_s: float) -> dict[str, Any]:
    extra, hog = CONDITIONS[name]
    out = out_root / name
    cmd = [sys.executable, "-m", "igate", "demo", *extra, "--out", str(out),
           "--set", f"identity.dlib.backend={backend}"]
    hog_proc = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if hog else None
    load_before = list(os.getloadavg())
    t0 = time.monotonic()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        rc: Any = p.returncode
        text = p.stdout + p.stderr
    except subprocess.TimeoutExpired as e:
        rc, text = "timeout", (e.stdout or b"").decode(errors="replace") if isinstance(e.stdout, bytes) else (e.stdout or "")
    finally:
        if hog_proc is not None:
            hog_proc.kill()
            hog_proc.wait()
    wall = time.monotonic() - t0
    runs = sorted(out.glob("*/manifest.json")) if out.is_dir() else []
    run_dir = runs[-1].parent if runs else None
    return {"condition": name, "command": cmd, "hog": hog, "exit": rc, "wall_s": round(wall, 1),
            "loadavg_before": load_before, "loadavg_after": list(os.getloadavg()),
            "claims": _claims(text), "run_dir": str(run_dir) if run_dir else None,
            **_embed_figures(run_dir), "output_tail": text.splitlines()[-8:]}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m bench.demo_load")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--conditions", default=None, help=f"comma-separated, of {', '.join(CONDITIONS)}")
    ap.add_argument("--backend", default="onnx", help="onnx, dlib, or onnx,dlib: each condition on each, alternating")
    ap.add_argument("--repeat", type=int, default=1, help="run the whole sequence this many times")
    ap.add_argument("--timeout-s", type=float, default=600.0)
    ap.add_argument("--runs-dir", default=None, help="where the demo runs go (default: a new temporary directory, kept)")
    ap.add_argument("--json-out", default=None)
    args = ap.parse_args(argv)
    names = (args.conditions.split(",") if args.conditions else (["speed2"] if args.quick else ["speed2", "hog"]))
    bad = [n for n in names if n not in CONDITIONS]
    if bad:
        print(f"--conditions: unknown {', '.join(bad)}; expected some of {', '.join(CONDITIONS)}", file=sys.stderr)
        return 2
    # Kept (printed), so a failed audit can be looked into: run logs, no video, no template.
    root = Path(args.runs_dir) if args.runs_dir else Path(tempfile.mkdtemp(prefix="igate-bench-demo-"))
    backends = args.backend.split(",")
    if any(b not in ("onnx", "dlib") for b in backends):
        print(f"--backend: expected onnx, dlib or onnx,dlib, got {args.backend!r}", file=sys.stderr)
        return 2
    rows = []
    for k in range(max(1, args.repeat)):
        for n in names:
            for b in (backends if k % 2 == 0 else backends[::-1]):
                rows.append({**run_condition(n, backend=b, out_root=root / f"{k}-{b}", timeout_s=args.timeout_s),
                             "backend": b, "repeat": k})
    result = {"bench": "demo_load", "backends": backends, "host": host_info(), "runs_dir": str(root),
              "conditions": rows,
              "targets": {f"{r['condition']}_{r['backend']}_{r['repeat']}_audit_passes": r["exit"] == 0 for r in rows}}
    write_json(args.json_out, result)
    for r in rows:
        c = r["claims"]
        print(f"{r['condition']:7s} {r['backend']:4s} exit {r['exit']} in {r['wall_s']} s, claims {c['passed']}/{c['total']}, run {r['run_dir']}, "
              f"embed job median {r.get('job_ms_median')} ms, load {r['loadavg_before'][0]:.1f}->{r['loadavg_after'][0]:.1f}"
              + (f"; failed: {c['failed']}" if c["failed"] else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
