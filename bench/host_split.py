"""What splitting the swarm over agent hosts costs, apart from Zenoh and processes.

    python -m bench.host_split [--hosts 1,2,4] [--rounds 3] [--scenario random_1]
                               [--profile FILE]

The default run (HoAs-PALN, seed 0) through the networked runtime with every host in
this process, over the in-memory bus in virtual time (no network, no wall clock, no
other process): the same protocol a ``--processes N`` run speaks, its frames encoded,
signed, decoded and checked, with nothing of Zenoh. Printed per host count: the
**CPU time of this process** for the whole run (its median over the rounds, the
rounds alternating between host counts), the run's ``agent_calls`` and ``frames_wire``,
and its schedule digest, which must not depend on the count. The CPU of a Zenoh x4 run
minus this figure at 4 hosts is what processes, Zenoh and the kernel add.
``--profile FILE`` writes a cProfile of one more run at the largest count.
"""

from __future__ import annotations

import argparse
import cProfile
import statistics
import time
from typing import Any


def run(scenario: str, hosts: int) -> dict[str, Any]:
    """One run with ``hosts`` hosts in this process in virtual time: CPU s and figures."""
    from scenarios.resolve import resolve_run
    from swarm.metrics import schedule_digest
    from swarm.runtime.run import RunSpec
    from swarm.runtime.worldnode import NetRuntime
    from swarm.simulation import simulate
    from swarm.testing import VirtualClockLoop
    from transport.memory import MemoryTransport

    resolved = resolve_run(RunSpec(scenario=scenario))  # the run `swarm run` would make
    setup = resolved.setup
    bus = MemoryTransport(loop=VirtualClockLoop())
    assert bus.loop is not None
    cpu0 = time.process_time()
    rt = NetRuntime(resolved.host, [a.id for a in setup.agents], local_hosts=hosts, transport=bus,
                    loop=bus.loop, positions={a.id: (a.x, a.y) for a in setup.agents})
    try:
        _, rec = simulate(setup, resolved.config, rt)
    finally:
        rt.close()
        bus.loop.close()
    cpu = time.process_time() - cpu0
    return {"cpu_s": cpu, "agent_calls": rec.totals.agent_calls,
            "frames_wire": rec.totals.frames_wire, "digest": schedule_digest(rec.commits)[:12]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hosts", default="1,2,4", help="host counts, comma-separated")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--scenario", default="random_1")
    ap.add_argument("--profile", metavar="FILE", help="a cProfile of one run at the most hosts")
    a = ap.parse_args()
    try:
        counts = [int(x) for x in a.hosts.split(",") if x.strip()]
    except ValueError:
        ap.error(f"--hosts: not a list of whole numbers: {a.hosts!r}")
    if not counts or min(counts) < 1:
        ap.error("--hosts: each count must be >= 1")
    if a.rounds < 1:
        ap.error("--rounds must be >= 1")
    run(a.scenario, counts[0])  # imports and first-use caches, not counted
    got: dict[int, list[dict[str, Any]]] = {n: [] for n in counts}
    for r in range(a.rounds):
        for n in counts:
            got[n].append(run(a.scenario, n))
            print(f"  round {r + 1}: {n} host(s) {got[n][-1]['cpu_s']:.2f} s of CPU", flush=True)
    print(f"\n{a.scenario}, hoas-paln, seed 0, every host in this process, in virtual time; "
          f"median of {a.rounds}")
    print(f"{'hosts':>5} {'cpu s':>7} {'x 1st':>6} {'agent_calls':>11} {'frames_wire':>11} "
          f"{'digest':>12}")
    base = statistics.median(x["cpu_s"] for x in got[counts[0]])
    for n in counts:
        cpu = statistics.median(x["cpu_s"] for x in got[n])
        last = got[n][-1]
        print(f"{n:>5} {cpu:>7.2f} {cpu / base:>6.2f} {last['agent_calls']:>11} "
              f"{last['frames_wire']:>11} {last['digest']:>12}")
    if a.profile:
        with cProfile.Profile() as prof:
            run(a.scenario, max(counts))
        prof.dump_stats(a.profile)
        print(f"wrote {a.profile} (python -m pstats {a.profile})")


if __name__ == "__main__":
    main()
