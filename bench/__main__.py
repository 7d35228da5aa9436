"""Run every benchmark module in this package (or the ones named): ``python -m bench [name ...]``.

A benchmark is a module ``bench/<name>.py`` with ``main(argv) -> int``; results are
written under ``bench/results/`` by the benchmark itself.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path


def discover() -> list[str]:
    here = Path(__file__).resolve().parent
    return sorted(m.name for m in pkgutil.iter_modules([str(here)]) if not m.name.startswith("_"))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    names = argv or discover()
    unknown = [n for n in names if n not in discover()]
    if unknown:
        print(f"unknown benchmark(s): {', '.join(unknown)}; available: {', '.join(discover())}", file=sys.stderr)
        return 2
    worst = 0
    for name in names:
        print(f"== bench.{name}", flush=True)
        mod = importlib.import_module(f"bench.{name}")
        if not hasattr(mod, "main"):
            continue
        rc = int(mod.main([]) or 0)
        print(f"== bench.{name}: exit {rc}", flush=True)
        worst = max(worst, rc)
    return worst


if __name__ == "__main__":
    raise SystemExit(main())
