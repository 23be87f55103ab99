"""``python -m swarm.algorithms``: write the catalogue of the built-in algorithms from
their classes (:mod:`swarm.algorithms.catalogue`)."""

from swarm.algorithms.catalogue import main

raise SystemExit(main())
