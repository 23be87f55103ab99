"""The agent side: what an agent sees (views), what it commits (actions), the messages it
exchanges, the algorithm interface and the registry. Algorithms import only this, their
own package, and :mod:`swarm.rng`."""
