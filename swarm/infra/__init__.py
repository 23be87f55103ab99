"""Infrastructure helpers that know nothing of the swarm: files written atomically
(:mod:`swarm.infra.atomic_files`), files someone handed over read as UTF-8 and strict
JSON, each failure naming the file (:mod:`swarm.infra.textfiles`), the processes a run starts, reaped with it
(:mod:`swarm.infra.processes`), Ctrl-C and SIGTERM that cannot be lost
(:mod:`swarm.infra.interrupts`), the agents' error log a run keeps
(:mod:`swarm.infra.errorlog`) and numpy's BLAS in one thread for the command's processes
(:mod:`swarm.infra.blas`). They import nothing of the project (tests/test_layout.py
keeps it so)."""
