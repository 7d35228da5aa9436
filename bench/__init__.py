"""Benchmarks (not tests): ``python -m bench [--quick]`` runs them all (see docs/benchmarks.md).

Each benchmark is a module ``bench/<name>.py`` with ``main(argv) -> int`` accepting
``--quick`` and ``--json-out PATH``; the runner (``bench/__main__.py``) starts each in a
subprocess under a timeout and combines the results into ``bench/results/``.
Modules starting with ``_`` are shared helpers (scenes, the emulator child, run-log
statistics, the MobileFaceNet-architecture ONNX builder, the report table).
"""
