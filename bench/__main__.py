"""Run the benchmarks: ``python -m bench [--quick] [--timeout-scale X] [name ...]``.

Each benchmark runs in its own subprocess (``python -m bench.<name> --json-out F
[--quick]``) under a hard timeout, so one hung or crashed benchmark cannot stall the
others and process-global settings (the GIL switch interval, MediaPipe graphs) do not
leak between them.  The results are combined into
``bench/results/<host>-<YYYYMMDD>.json`` and a Markdown table
``bench/results/<host>-<YYYYMMDD>.md`` (also copied to ``bench/results/latest.md``),
with the load average before and after (the machine may be shared).

``--quick`` is a ~2-3 min smoke run (short windows, fewer frames); not part of the tests.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"

#: name -> (timeout s full, timeout s quick), in run order
BENCHES: dict[str, tuple[float, float]] = {
    "stream_latency": (120.0, 60.0),
    "stream_latency_hands": (150.0, 60.0),
    "stream_latency_python": (150.0, 60.0),
    "svm_predict": (180.0, 60.0),
    "stages": (400.0, 120.0),
    "peer": (400.0, 120.0),
    "e2e": (300.0, 120.0),
    "scaling": (300.0, 150.0),
    "embedder": (400.0, 150.0),
    "embedder_policy": (300.0, 120.0),
    "demo_load": (900.0, 450.0),
    "binding": (900.0, 300.0),
    "e2e_hands": (420.0, 150.0),
    "rerun_cost": (300.0, 120.0),
}


#: benchmark name -> (module, extra arguments) where one module runs under several conditions
VARIANTS: dict[str, tuple[str, list[str]]] = {
    "stream_latency_hands": ("stream_latency", ["--load", "hands"]),
    "stream_latency_python": ("stream_latency", ["--load", "python"]),
    "embedder_policy": ("embedder", ["--policy-only"]),
}


def run_one(name: str, *, quick: bool, timeout_s: float, out_dir: Path) -> dict:
    out = out_dir / f"{name}.json"
    module, extra = VARIANTS.get(name, (name, []))
    cmd = [sys.executable, "-m", f"bench.{module}", *extra, "--json-out", str(out)] + (["--quick"] if quick else [])
    t0 = time.monotonic()
    print(f"== bench.{name} (timeout {timeout_s:.0f} s)", flush=True)
    log_path = out_dir / f"{name}.log"
    with open(log_path, "w") as log:
        try:
            proc = subprocess.run(cmd, cwd=str(HERE.parent), stdout=log, stderr=subprocess.STDOUT, timeout=timeout_s)
            rc = proc.returncode
        except subprocess.TimeoutExpired:
            rc = "timeout"
    dt = time.monotonic() - t0
    res: dict = {"exit": rc, "seconds": round(dt, 1)}
    if out.exists():
        res["result"] = json.loads(out.read_text())
    else:
        tail = log_path.read_text(errors="replace").splitlines()[-15:]
        res["log_tail"] = tail
    print(f"== bench.{name}: exit {rc} in {dt:.0f} s", flush=True)
    return res


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m bench", description=__doc__.split("\n")[0])
    ap.add_argument("names", nargs="*", help=f"benchmarks to run (default all: {', '.join(BENCHES)})")
    ap.add_argument("--quick", action="store_true", help="~2-3 min smoke run")
    ap.add_argument("--timeout-scale", type=float, default=1.0, help="multiply every timeout (a loaded machine)")
    ap.add_argument("--out", default=None, help="results file stem (default bench/results/<host>-<date>)")
    args = ap.parse_args(argv)
    names = args.names or list(BENCHES)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        print(f"unknown benchmark(s): {', '.join(unknown)}; available: {', '.join(BENCHES)}", file=sys.stderr)
        return 2
    host = socket.gethostname()
    stamp = _dt.datetime.now(_dt.timezone.utc)
    from bench._common import host_info

    combined: dict = {"started_utc": stamp.isoformat(timespec="seconds"), "quick": args.quick,
                      "host": host_info(), "loadavg_before": list(os.getloadavg()), "benches": {}}
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="igate-bench-") as td:
        for name in names:
            full, quick = BENCHES[name]
            combined["benches"][name] = run_one(name, quick=args.quick, timeout_s=(quick if args.quick else full)
                                                * args.timeout_scale, out_dir=Path(td))
            combined["benches"][name]["loadavg_after"] = list(os.getloadavg())
    combined["loadavg_after"] = list(os.getloadavg())
    combined["total_s"] = round(time.monotonic() - t0, 1)
    stem = Path(args.out) if args.out else RESULTS / f"{host}-{stamp:%Y%m%d}{'-quick' if args.quick else ''}"
    stem.parent.mkdir(parents=True, exist_ok=True)
    json_path = stem.with_suffix(".json")
    json_path.write_text(json.dumps(combined, indent=2) + "\n")
    from bench._report import render

    md = render(combined, json_name=json_path.name)
    md_path = stem.with_suffix(".md")
    md_path.write_text(md)
    if not args.quick and not args.names:
        shutil.copyfile(md_path, RESULTS / "latest.md")
    print(md)
    print(f"results: {json_path}\ntable:   {md_path}")
    failed = [n for n, r in combined["benches"].items() if r["exit"] != 0]
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
