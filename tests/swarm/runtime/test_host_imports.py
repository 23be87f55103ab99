"""An agent-host process imports only what a host needs: every spawned host pays its own
start-up, so SciPy, Matplotlib, PyTorch, aiohttp and the OpenAI client stay out of it
unless its algorithm needs them. Checked in a fresh interpreter that does what a spawned
host does: import its entry, take the run's configuration off the wire, build the host
and its radio, and run an epoch of HoAs-PALN with range queries."""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("scipy", "matplotlib", "torch", "aiohttp", "openai")

HOST = """
import sys
import numpy as np
from swarm.runtime import launch  # the spawned host's entry point
from swarm.runtime.backplane import host_config_from_wire, host_config_to_wire
from swarm.runtime.base import OnAir
from swarm.runtime.host import lockstep_epoch, make_host
from swarm.runtime.spec import HostSpec
from swarm.agent.views import Kind
from swarm.testing import me, view
from transport.frame import encode_batch

ids = list(range(12))
wire = host_config_to_wire(HostSpec.of("hoas-paln", seed=0, cell_km=8.0), ids)
assert not [m for m in {HEAVY!r} if m in sys.modules], "before the host was built"
spec, agents = host_config_from_wire(wire)
host, _ = make_host(spec, agents)
kinds = (Kind.UAV, Kind.WORKER, Kind.VEHICLE)
views = [view(me(a, kinds[a % 3], 1.5 * a, (a % 4) * 2.0), [], []) for a in ids]
on_air = OnAir(np.array(ids), np.array([[1.5 * a, (a % 4) * 2.0] for a in ids]),
               np.full(len(ids), 8.0))
out = lockstep_epoch(host, 0, on_air, views,
                     lambda o: [host.receive(encode_batch(v)) for v in o.values()])
assert len(out.commits) == len(ids) and out.phases > 1
print(" ".join(sorted({{m.split(".")[0] for m in sys.modules}} & set({HEAVY!r}))))
"""


@pytest.mark.parametrize("algo", ["hoas-paln"])
def test_an_agent_host_imports_no_heavy_library(algo: str) -> None:
    done = subprocess.run([sys.executable, "-c", HOST.format(HEAVY=HEAVY)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == [], f"a {algo} host imported {done.stdout.strip()}"
