"""Benchmarks: ``python -m bench NAME [--json]``; the last line printed is one JSON object.

Speed is measured here, never asserted in tests. Every benchmark pins itself to one core where
it says "one core", warms up first, and reports medians over repeated runs with their spread.
"""
