"""Runtimes: the one agent-host loop and the drivers that move its bytes and keep its time
(in memory; Zenoh host and world nodes, in this process or spawned ones)."""
