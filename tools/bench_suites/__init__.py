"""Benchmark suites for `python -m tools.bench`.

Each module here exposes `run(cfg) -> list[dict]`: one dict per measured row, with at
least `name`, `value` and `unit` keys (plus any extra columns). `tools.bench` prints
them as a table and writes them as JSON.
"""
