"""Benchmarks of ``behavior-id benchmark`` and ``soak``: throughput, overhead, memory, real time."""
