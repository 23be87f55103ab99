"""What authentication costs: the default run over Zenoh with four agent-host processes,
with every frame and control message signed and verified (keyed BLAKE2b) and with the
MAC switched off (``RunSpec(authenticate=False)``: the same wire shape, an empty tag,
nothing checked; only this bench uses it).

    python -m bench.auth_cost [--repeat 3] [--processes 4]

Per run, in a fresh process: ``wall s`` is that whole process, start to exit; ``cpu s``
its user + system CPU and that of every process it spawned. The digests must agree.
Then the cost per payload: signing and verifying one radio-batch-sized payload.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time

_CHILD = """
import json, sys
from tools.runs.single import RunSpec, run_once
res = run_once(RunSpec(transport="zenoh", processes={processes}, authenticate={auth}))
print(json.dumps({{"digest": res["schedule_digest"], "rejected": res["frames"]["frames_rejected"],
                  "frames": res["frames"]["frames_sent"]}}))
"""


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def one(auth: bool, processes: int) -> dict[str, float | str]:
    cpu0, t0 = _cpu_children(), time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _CHILD.format(processes=processes, auth=auth)],
                         check=True, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _cpu_children() - cpu0
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    return {"wall": wall, "cpu": cpu, **doc}


def per_payload(n: int = 20_000, size: int = 300) -> tuple[float, float]:
    """Microseconds to sign, and to verify, one payload of ``size`` bytes (a radio batch of
    a few frames), through :class:`SignedTransport` over the in-memory transport."""
    from transport.auth import SignedTransport, new_key
    from transport.memory import MemoryTransport

    bus = MemoryTransport()
    key = new_key()
    tx = SignedTransport(bus, "bench", key, "h0")
    rx = SignedTransport(bus, "bench", key, "h1")
    body = bytes(size)
    t0 = time.perf_counter()
    for _ in range(n):
        tx.publish("swarm/bench/radio/1/2", body)
    sign = (time.perf_counter() - t0) / n * 1e6
    wires = [w for _k, w in bus._pending]
    t0 = time.perf_counter()
    for w in wires:
        rx.open("swarm/bench/radio/1/2", w)
    verify = (time.perf_counter() - t0) / n * 1e6
    assert rx.rejected == 0
    return sign, verify


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--processes", type=int, default=4)
    a = ap.parse_args()
    rows: dict[bool, list[dict[str, float | str]]] = {True: [], False: []}
    for _ in range(a.repeat):  # interleaved, so a slow spell of the machine hits both
        for auth in (True, False):
            rows[auth].append(one(auth, a.processes))
    digests = {str(r["digest"]) for rs in rows.values() for r in rs}
    print(f"default run over Zenoh x{a.processes}, {a.repeat} runs each "
          f"(whole process; median [min-max])")
    print(f"{'':14s} {'wall s':>22s} {'cpu s':>22s}  frames")
    med = {}
    for auth, label in ((True, "with MAC"), (False, "without MAC")):
        w = [float(r["wall"]) for r in rows[auth]]
        c = [float(r["cpu"]) for r in rows[auth]]
        med[auth] = (statistics.median(w), statistics.median(c))
        print(f"{label:14s} {med[auth][0]:8.2f} [{min(w):5.2f}-{max(w):5.2f}]    "
              f"{med[auth][1]:8.2f} [{min(c):5.2f}-{max(c):5.2f}]  {rows[auth][0]['frames']}")
    print(f"cost of the MAC: wall {100 * (med[True][0] / med[False][0] - 1):+.1f} %, "
          f"cpu {100 * (med[True][1] / med[False][1] - 1):+.1f} %; "
          f"digests {'agree' if len(digests) == 1 else 'DIFFER: ' + ', '.join(digests)}")
    sign, verify = per_payload()
    print(f"per 300-byte payload: sign + wrap {sign:.1f} µs, unwrap + verify {verify:.1f} µs")


if __name__ == "__main__":
    main()
