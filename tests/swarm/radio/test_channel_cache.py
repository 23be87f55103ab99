"""The medium's compiled loop is made once per installation, in either form: the built
extension (the default) is built by one process and loaded by every other without numba,
with the JIT form's outcomes to the bit, and a build that cannot be made falls back to the
JIT once and for all; the JIT form (``SWARM_CHANNEL_LOOP=jit``) compiles once and every
later process loads each entry point from numba's cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

#: the JIT form, whatever the caller's environment says
JIT = {**os.environ, "SWARM_CHANNEL_LOOP": "jit"}

PROBE = """
import json
from swarm.radio.channel import compiled
from swarm.radio.channel.medium import warm_kernel
k = compiled.kernel(warm_kernel)  # on a cold cache: compiles, under the lock
warm_kernel()  # every entry point called once
print(json.dumps({n: [sum(getattr(k, n).stats.cache_hits.values()),
                      sum(getattr(k, n).stats.cache_misses.values())]
                  for n in ("simulate", "access_tiles", "near")}))
"""


#: every test here in one process of the suite, one after another: they share one numba
#: cache (below), and a compile holds the machine's build lock anyway
pytestmark = pytest.mark.xdist_group("numba-cache")

ColdStart = tuple[list[dict[str, list[int]]], dict[str, str]]


def _probe(env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", PROBE], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


@pytest.fixture(scope="module")
def cold_start(tmp_path_factory: pytest.TempPathFactory) -> ColdStart:
    """Two processes started at once on an empty numba cache (``NUMBA_CACHE_DIR``), and
    the JIT form's environment on the cache they left: the module's JIT-form tests use it
    warm, so the suite compiles the JIT form once (about 35 s of CPU), not once more into
    the package's own cache."""
    env = {**JIT, "NUMBA_CACHE_DIR": str(tmp_path_factory.mktemp("numba"))}
    procs = [_probe(env) for _ in range(2)]
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=900)
        assert p.returncode == 0, err[-2000:]
        outs.append(dict(json.loads(out.strip().splitlines()[-1])))
    return outs, env


@pytest.mark.slow
def test_two_processes_on_a_cold_cache_compile_the_loop_once(cold_start: ColdStart) -> None:
    """Two processes that start at once on an empty numba cache: one compiles under the
    machine lock, which takes seconds; the other waits for it and loads every entry point
    from the cache it wrote."""
    outs, _env = cold_start
    compiled = [any(misses for _, misses in o.values()) for o in outs]
    assert compiled.count(True) == 1, outs  # one compiled, the other only loaded
    loaded = outs[compiled.index(False)]
    assert all(hits >= 1 for hits, _ in loaded.values()), loaded


@pytest.mark.slow
def test_a_later_process_loads_the_compiled_loop_from_the_cache(cold_start: ColdStart) -> None:
    out, err = _probe(cold_start[1]).communicate(timeout=600)
    again = dict(json.loads(out.strip().splitlines()[-1]))
    assert all(hits >= 1 and misses == 0 for hits, misses in again.values()), (again, err)


@pytest.mark.slow
def test_the_loop_loads_without_scipy_and_numbas_linear_algebra_still_works(
        cold_start: ColdStart) -> None:
    """numba asks SciPy whether a BLAS is there when its array library loads (0.28 s of
    SciPy); the medium's JIT form loads that library without it, and numba's own linear
    algebra, compiled afterwards in the same process, still finds SciPy's BLAS."""
    code = """
import sys
import numpy as np
from swarm.radio.channel.medium import warm_kernel
warm_kernel()
assert "scipy.linalg" not in sys.modules, "scipy.linalg was imported"
from numba import njit
dot = njit(lambda a, b: np.dot(a, b))
assert dot(np.ones(3), np.arange(3.0)) == 3.0
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600, env=cold_start[1])
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


# ---------------------------------------------------------------------- the built form
OUTCOMES = """
import hashlib, json, sys
import numpy as np
from swarm.radio.channel import compiled
from swarm.radio.channel.medium import Medium, Receivers, Transmissions
from swarm.radio.channel.profiles import load_profile
from swarm.radio.channel.scene import parse_scene, run_scene

h = hashlib.sha256()
# a scene through the whole command's path, and worlds that reach every entry point
# (CSMA in one access window and over several, ALOHA), with and without fading
h.update(json.dumps(run_scene(parse_scene(json.load(open(sys.argv[1]))))).encode())
ids = np.arange(60)
for name, spread in (("wifi", 3e3), ("wifi", 4e4), ("ns3-80211a", 50.0), ("lora-sf7", 3e3)):
    med = Medium(load_profile(name), 7, radius_km=8.0)
    u = (ids * 0.6180339887) % 1.0
    x, y = u * spread, ((ids * 0.41421356) % 1.0) * spread
    ready = ((ids * 0.7320508) % 1.0) * 2e-3
    o = med.run(3, 1, Transmissions(ids, x, y, np.full(60, 40), ready), Receivers(ids, x, y))
    for a in (o.tx, o.receiver, o.delivered, o.cause, o.start_s, o.end_s):
        h.update(np.ascontiguousarray(a).tobytes())
print(json.dumps({"digest": h.hexdigest(), "numba": "numba" in sys.modules,
                  "built_here": compiled.BUILT_HERE,
                  "file": getattr(compiled.kernel(), "__file__", "")}))
"""


def _outcomes(env: dict[str, str]) -> dict[str, object]:
    scene = Path(__file__).resolve().parents[3] / "docs" / "examples" / "scene.json"
    out = subprocess.run([sys.executable, "-c", OUTCOMES, str(scene)], capture_output=True,
                         text=True, timeout=900, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.slow
def test_the_built_loop_gives_the_jits_outcomes_without_numba(
        cold_start: ColdStart) -> None:
    """The installation's built loop (built here first if it has none) and numba's JIT
    give the same outcomes to the bit on a scene and on worlds that reach every entry
    point; the process that loads the built loop never imports numba."""
    built = _outcomes({k: v for k, v in os.environ.items() if k != "SWARM_CHANNEL_LOOP"})
    jit = _outcomes(cold_start[1])
    assert built["file"] and not jit["file"].endswith(".so"), (built, jit)
    assert built["numba"] is False and jit["numba"] is True
    assert built["digest"] == jit["digest"]


@pytest.mark.slow
def test_two_processes_on_no_built_loop_build_it_once(tmp_path: Path) -> None:
    """Two processes that start at once where no built loop is (``SWARM_CHANNEL_LOOP_DIR``
    an empty folder): one builds it under the machine lock, the other waits and loads
    the file it wrote; both give the same outcomes, and no build folder is left."""
    env = {**os.environ, "SWARM_CHANNEL_LOOP": "built", "SWARM_CHANNEL_LOOP_DIR": str(tmp_path)}
    scene = Path(__file__).resolve().parents[3] / "docs" / "examples" / "scene.json"
    procs = [subprocess.Popen([sys.executable, "-c", OUTCOMES, str(scene)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
             for _ in range(2)]
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=1800)
        assert p.returncode == 0, err[-2000:]
        outs.append(json.loads(out.strip().splitlines()[-1]))
    assert sorted(o["built_here"] for o in outs) == [False, True], outs
    assert {o["digest"] for o in outs} == {outs[0]["digest"]}
    assert all(o["numba"] is False or o["built_here"] for o in outs), outs
    names = sorted(p.name for p in tmp_path.iterdir())
    assert len(names) == 1 and names[0].startswith("swarm_channel_loop_"), names


@pytest.mark.slow
def test_a_loop_that_cannot_be_built_falls_back_to_the_jit_once(
        tmp_path: Path, cold_start: ColdStart) -> None:
    """With a C compiler that fails (``CC=false``), the build fails: the run goes on in
    the JIT form with the same outcomes, a one-line note of why is left, and the next
    process reads it and does not try again."""
    env = {**os.environ, "SWARM_CHANNEL_LOOP": "built", "SWARM_CHANNEL_LOOP_DIR": str(tmp_path),
           "CC": "false", "NUMBA_CACHE_DIR": cold_start[1]["NUMBA_CACHE_DIR"]}
    first = _outcomes(env)
    notes = list(tmp_path.glob("*.failed.txt"))
    assert len(notes) == 1 and len(notes[0].read_text().strip().splitlines()) == 1, notes
    assert "failed" in notes[0].read_text()
    assert first["numba"] is True and first["built_here"] is True
    again = _outcomes(env)
    assert again["built_here"] is False and again["digest"] == first["digest"]
    assert not [p for p in tmp_path.iterdir() if p.suffix == ".so" or p.name.startswith(".build")]
