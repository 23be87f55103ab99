"""Benchmarks and offline checks that print their figures (``python -m bench.NAME``):
runtimes and latency, memory, Zenoh, authentication cost, baselines, bounds and hindsight
against the exact optimum, the loss sweep, the learned rows, the live view's cost, fuzzing.
Performance targets live here, never as timed assertions in the tests."""
