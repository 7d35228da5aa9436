"""Benchmarks (not tests): ``python -m bench`` runs them all, results go to bench/results/.

Each benchmark is a module ``bench/<name>.py`` exposing ``main(argv: list[str] | None = None) -> int``.
"""
