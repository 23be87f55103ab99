"""Infrastructure helpers that know nothing of the swarm: files written atomically
(:mod:`swarm.infra.atomic_files`) and the processes a run starts, reaped with it
(:mod:`swarm.infra.processes`). They import nothing of the project
(tests/test_layout.py keeps it so)."""
