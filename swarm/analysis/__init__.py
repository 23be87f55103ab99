"""Offline analysis of scenarios, outside the swarm: the sound upper bound on completion
(:mod:`swarm.analysis.bounds`), the exact optimum of small instances
(:mod:`swarm.analysis.exact`) and the hindsight planner, a whole-horizon schedule that
the real world replays (:mod:`swarm.analysis.hindsight`).

They read the world's setup with full knowledge, which no agent has, so nothing below
``tools`` imports them (tests/test_layout.py keeps it so): the bound command, the runner
(which plans the ``hindsight`` row before its run), the comparisons, the benchmarks and
the tests do.
"""
