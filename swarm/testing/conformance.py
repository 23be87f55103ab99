"""The algorithm conformance kit: what every algorithm must do, checked on real runs.

Run it on your own algorithm (registered or not)::

    from swarm.testing import check_algorithm
    check_algorithm(MyAlgorithm)            # raises ConformanceError listing what is wrong

An algorithm must

* **terminate**: every epoch ends within the phase cap, without an agent raising;
* **stay in its action set**: commit only points from its own view, of its role's kind
  (workers tasks, vehicles charge points), and stay while busy;
* **be deterministic** under a seed: the same run twice gives the same commits;
* **keep the send-every-phase contract**: every neighbour an agent waits for
  (``Step.expect``) sends in that phase (a standing frame counts: it stands for it);
* **declare standing truly** (``Step.standing``): the same commits with standing frames
  honoured and with every agent called in every phase (``--standing off``);
* **use local information only** (unless it declares ``Knowledge.GLOBAL``): a second
  cluster far out of radio and sensing range changes no decision of the first;
* **stay off the wire and out of the world**: its modules import neither a runtime, the
  radio, the world, a transport, nor the scenario and tool layers.

Each check runs the algorithm in the in-memory runtime on a small seeded world
(:func:`small_world`, or the ``setup`` you pass) through the real world engine.
"""

from __future__ import annotations

import ast
import inspect
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from swarm.agent.actions import ActionKind
from swarm.agent.algorithm import Algorithm, Knowledge, Params
from swarm.agent.registry import make_params
from swarm.agent.views import EpochView, Kind
from swarm.radio import RadioConfig
from swarm.rng import generator
from swarm.runtime.base import EpochOutcome
from swarm.runtime.host import AgentHost, batches
from swarm.runtime.spec import HostSpec, cell_km_of
from swarm.simulation import RunConfig, RunRecord, simulate_in_memory
from swarm.world import AgentSpec, PointSpec, World, WorldSetup
from transport.frame import decode_batch

MAX_PHASES = 2000
FORBIDDEN_IMPORTS = ("transport", "zenoh", "swarm.runtime", "swarm.radio", "swarm.world",
                     "swarm.simulation", "tools", "scenarios")


class ConformanceError(AssertionError):
    """One or more conformance checks failed; the message lists each failure."""


@dataclass
class Recorder:
    """What a recorded run saw: every view and outcome by epoch, and every breach of the
    send/expect contract as (epoch, phase, waiter, silent sender). Fed by the memory
    runtime's epoch observer and phase observer (no runtime subclass)."""

    views: dict[tuple[int, int], EpochView] = field(default_factory=dict)
    outcomes: dict[int, EpochOutcome] = field(default_factory=dict)
    silent: list[tuple[int, int, int, int]] = field(default_factory=list)

    def epoch(self, epoch: int, views: Sequence[EpochView], outcome: EpochOutcome) -> None:
        for v in views:
            self.views[(epoch, v.me.id)] = v
        self.outcomes[epoch] = outcome

    def phase(self, host: AgentHost, out: Mapping[str, list[bytes]]) -> None:
        if not host.pending or host.capped:
            return  # the epoch is over: these frames are never delivered
        # (a frame with no body says its sender is silent: a shared medium's notice)
        senders = {f.sender for _, data in batches(out) for f in decode_batch(data)[0]
                   if f.body is not None}
        for a in host.active:
            for s in host.expects.get(a) or ():
                if s not in senders and not host.stands(s):
                    self.silent.append((host.epoch, host.phase, a, s))


@dataclass
class Recording:
    runtime: Recorder
    world: World
    record: RunRecord


def record(algo: type[Algorithm], setup: WorldSetup, *, params: Params | None = None,
           seed: int = 0, limit: float = 40.0, interval: float = 5.0,
           standing: bool = True, radio: RadioConfig | None = None) -> Recording:
    """Run ``algo`` on ``setup`` in the memory runtime, recording what it saw (``standing``
    False: every agent is called in every phase, whatever it declares)."""
    p = params if params is not None else make_params(algo, {})
    spec = HostSpec(algo, p, seed, radio=radio or RadioConfig(),
                    cell_km=cell_km_of(setup.agents),
                    max_phases=MAX_PHASES, standing=standing)
    rec = Recorder()
    world, run = simulate_in_memory(setup, spec, RunConfig(interval=interval, limit_time=limit),
                                    observe=rec.epoch, on_phase=rec.phase)
    return Recording(rec, world, run)


#: The recordings the read-only checks share (terminates, action set, sends every phase):
#: they look at the same default run of an algorithm on a world, so it runs once for them.
#: check_deterministic never uses it (it must run twice), nor do the checks that run with
#: other settings. Bounded: the few most recent (algorithm, world, parameters).
_SHARED: OrderedDict[tuple[Any, ...], tuple[WorldSetup, Recording]] = OrderedDict()
_SHARED_MAX = 4


def _observed(algo: type[Algorithm], setup: WorldSetup, params: Params | None) -> Recording:
    """:func:`record` with the defaults, shared by the read-only checks (see ``_SHARED``)."""
    p = params if params is not None else make_params(algo, {})
    key = (algo, id(setup), p.model_dump_json())
    hit = _SHARED.get(key)
    if hit is not None and hit[0] is setup:  # (the world itself: an id can be reused)
        _SHARED.move_to_end(key)
        return hit[1]
    r = record(algo, setup, params=p)
    _SHARED[key] = (setup, r)
    while len(_SHARED) > _SHARED_MAX:
        _SHARED.popitem(last=False)
    return r


# ------------------------------------------------------------------ worlds
def small_world(seed: int = 0, *, size: float = 12.0, uavs: int = 8, workers: int = 10,
                vehicles: int = 5, tasks: int = 16, charges: int = 6) -> WorldSetup:
    """A small seeded world dense enough that every method has something to decide."""
    g = generator(seed, "conformance-world")
    agents: list[AgentSpec] = []
    n = 0
    for kind, count in ((Kind.UAV, uavs), (Kind.WORKER, workers), (Kind.VEHICLE, vehicles)):
        for _ in range(count):
            x, y = (float(v) for v in g.uniform(0, size, 2))
            up = float(g.uniform(0, 10))
            if kind == Kind.UAV:
                full = 40.0
                agents.append(AgentSpec(n, kind, x, y, 1.0, 8.0, up, up + 60, full_power=full,
                                        power=float(g.uniform(10, full))))
            elif kind == Kind.WORKER:
                agents.append(AgentSpec(n, kind, x, y, 0.3, 8.0, up, up + 60))
            else:
                agents.append(AgentSpec(n, kind, x, y, 0.5, 8.0, up, up + 60, charge_rate=10.0))
            n += 1
    pts = g.uniform(0, size, (tasks + charges, 2))
    return WorldSetup(size, size, tuple(agents),
                      tuple(PointSpec(k, float(x), float(y), 3.0) for k, (x, y) in
                            enumerate(pts[:tasks])),
                      tuple(PointSpec(k, float(x), float(y)) for k, (x, y) in
                            enumerate(pts[tasks:])))


def _cluster(cx: float, cy: float, first_id: int, first_point: int
             ) -> tuple[list[AgentSpec], list[PointSpec], list[PointSpec]]:
    offs = [(0, 0), (1.5, 0.5), (-1, 1), (0.5, -1.5), (2, 2), (-2, -1)]
    agents = [AgentSpec(first_id + k, Kind.UAV, cx + dx, cy + dy, 1.0, 8.0, 0.0, 60.0,
                        full_power=40.0, power=40.0 - 7 * k) for k, (dx, dy) in enumerate(offs[:3])]
    agents += [AgentSpec(first_id + 3 + k, Kind.WORKER, cx + dy, cy + dx, 0.3, 8.0, 0.0, 60.0)
               for k, (dx, dy) in enumerate(offs[:4])]
    agents += [AgentSpec(first_id + 7 + k, Kind.VEHICLE, cx - dx, cy - dy, 0.5, 8.0, 0.0, 60.0,
                         charge_rate=10.0) for k, (dx, dy) in enumerate(offs[:2])]
    tasks = [PointSpec(first_point + k, cx + 0.7 * dx + 0.3, cy + 0.7 * dy - 0.2, 3.0)
             for k, (dx, dy) in enumerate(offs)]
    charges = [PointSpec(first_point + k, cx + dx * 1.3, cy - dy) for k, (dx, dy) in
               enumerate(offs[:2])]
    return agents, tasks, charges


def two_clusters(far: bool = True) -> tuple[WorldSetup, WorldSetup, set[int]]:
    """Cluster A alone, and A with a cluster B 99 km away (out of every radius)."""
    a = _cluster(10, 10, 0, 0)
    b = _cluster(80, 80, 100, 100)
    alone = WorldSetup(100, 100, tuple(a[0]), tuple(a[1]), tuple(a[2]))
    both = WorldSetup(100, 100, tuple(a[0] + b[0]), tuple(a[1] + b[1]), tuple(a[2] + b[2]))
    return alone, both, {s.id for s in a[0]}


# ------------------------------------------------------------------ checks
def check_terminates(algo: type[Algorithm], setup: WorldSetup, *,
                     params: Params | None = None) -> None:
    r = _observed(algo, setup, params)
    errors = []
    if r.record.phase_timeouts or r.record.agent_errors:
        errors.append(f"{r.record.phase_timeouts} agents forced at the phase cap, "
                      f"{r.record.agent_errors} agent errors")
    long = [e for e, o in r.runtime.outcomes.items() if o.phases >= MAX_PHASES]
    if long:
        errors.append(f"epochs {long[:5]} reached the phase cap of {MAX_PHASES}")
    n_commits = sum(len(o.commits) for o in r.runtime.outcomes.values())
    if n_commits != sum(e["agents"] for e in r.record.epochs) or n_commits == 0:
        errors.append(f"{n_commits} commits for {sum(e['agents'] for e in r.record.epochs)} "
                      f"online agents")
    _raise(algo, "terminates", errors)


def check_action_set(algo: type[Algorithm], setup: WorldSetup, *,
                     params: Params | None = None) -> None:
    r = _observed(algo, setup, params)
    local = algo.knowledge == Knowledge.LOCAL
    errors = []
    if r.world.counters.invalid_commits:
        errors.append(f"the world rejected {r.world.counters.invalid_commits} commits")
    moved = 0
    for epoch, o in r.runtime.outcomes.items():
        for aid, c in o.commits.items():
            v = r.runtime.views[(epoch, aid)]
            act = c.action
            where = f"agent {aid} ({v.me.kind.name.lower()}) in epoch {epoch}"
            if v.me.busy:
                if act.kind != ActionKind.STAY:
                    errors.append(f"{where} is busy but committed {act.label()}")
                continue
            if act.kind in (ActionKind.TASK, ActionKind.CHARGE):
                is_task = act.kind == ActionKind.TASK
                what = "task" if is_task else "charge point"
                if v.me.kind == (Kind.VEHICLE if is_task else Kind.WORKER):
                    errors.append(f"{where} committed a {what}")
                elif local and act.point not in {p.id for p in (v.tasks if is_task
                                                                  else v.charges)}:
                    errors.append(f"{where} committed {what} {act.point}, not in its view")
                moved += 1
    if not moved:
        errors.append("no agent ever committed a task or charge point")
    _raise(algo, "stays in its action set", errors)


def check_deterministic(algo: type[Algorithm], setup: WorldSetup, *,
                        params: Params | None = None, seed: int = 4) -> None:
    a = record(algo, setup, params=params, seed=seed)
    b = record(algo, setup, params=params, seed=seed)
    errors = []
    x, y = a.record.commits, b.record.commits
    if x != y:
        first = next((i for i, (p, q) in enumerate(zip(x, y, strict=False)) if p != q),
                     min(len(x), len(y)))
        errors.append(f"two runs with seed {seed} differ from commit {first} on "
                      f"(epoch, agent, action) {x[first] if first < len(x) else None} vs "
                      f"{y[first] if first < len(y) else None}")
    _raise(algo, "deterministic under a seed", errors)


def check_sends_every_phase(algo: type[Algorithm], setup: WorldSetup, *,
                            params: Params | None = None) -> None:
    r = _observed(algo, setup, params)
    errors = [f"epoch {e} phase {p}: agent {a} waits for {s}, which sent nothing"
              for e, p, a, s in r.runtime.silent[:5]]
    if len(r.runtime.silent) > 5:
        errors.append(f"... {len(r.runtime.silent) - 5} more")
    _raise(algo, "keeps the send-every-phase contract", errors)


def check_standing(algo: type[Algorithm], setup: WorldSetup, *,
                   params: Params | None = None) -> None:
    """A standing declaration is true: honouring it changes no commit and no radio count,
    lossless and with a lossy radio (where what a receiver hears differs by phase)."""
    errors = []
    for radio in (RadioConfig(), RadioConfig(loss=0.3)):
        on = record(algo, setup, params=params, radio=radio)
        off = record(algo, setup, params=params, radio=radio, standing=False)
        where = f"with loss {radio.loss:g}"
        if on.record.commits != off.record.commits:
            errors.append(f"{where}: the commits differ with standing frames honoured and "
                          f"with every agent called every phase (a declaration is not true)")
        sent = [(e["frames_sent"], e["frames_delivered"]) for e in on.record.epochs]
        if sent != [(e["frames_sent"], e["frames_delivered"]) for e in off.record.epochs]:
            errors.append(f"{where}: the radio's frames differ with and without standing")
    _raise(algo, "declares standing truly", errors)


def check_local_only(algo: type[Algorithm], *, params: Params | None = None) -> None:
    if algo.knowledge != Knowledge.LOCAL:
        return
    alone_setup, both_setup, a_ids = two_clusters()
    alone = record(algo, alone_setup, params=params, limit=30)
    both = record(algo, both_setup, params=params, limit=30)
    errors = []
    mine = [c for c in both.record.commits if c[1] in a_ids]
    if mine != alone.record.commits:
        errors.append("a cluster 99 km away (out of every radius) changed the decisions of "
                      "the first")
    if not any(c[2].kind != ActionKind.STAY for c in alone.record.commits):
        errors.append("the cluster alone never moved (the check would prove nothing)")
    _raise(algo, "uses local information only", errors)


def check_imports(algo: type[Algorithm]) -> None:
    errors = []
    for klass in algo.__mro__:
        if not (isinstance(klass, type) and issubclass(klass, Algorithm)) or klass is Algorithm:
            continue
        module = inspect.getmodule(klass)
        if module is None:
            continue
        try:
            tree = ast.parse(inspect.getsource(module))
        except (OSError, TypeError):
            continue  # no source (built dynamically): nothing to read
        for node in ast.walk(tree):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                    else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            errors += [f"{klass.__name__} ({module.__name__}) imports {m}" for m in mods
                       if m.startswith(FORBIDDEN_IMPORTS)]
    _raise(algo, "stays off the wire and out of the world", errors)


CHECKS: dict[str, Callable[..., None]] = {
    "terminates": check_terminates,
    "action_set": check_action_set,
    "deterministic": check_deterministic,
    "sends_every_phase": check_sends_every_phase,
    "standing": check_standing,
}


def check_algorithm(algo: type[Algorithm] | str, *, params: dict[str, Any] | None = None,
                    setup: WorldSetup | None = None) -> None:
    """Run every check; raise one :class:`ConformanceError` naming each failure."""
    if isinstance(algo, str):
        from swarm.algorithms import get_algorithm

        algo = get_algorithm(algo)
    p = make_params(algo, params or {})
    world = setup if setup is not None else small_world()
    cls = algo
    runs: list[Callable[[], None]] = [
        *(lambda fn=fn: fn(cls, world, params=p) for fn in CHECKS.values()),
        lambda: check_local_only(cls, params=p),
        lambda: check_imports(cls),
    ]
    failures: list[str] = []
    for run in runs:
        try:
            run()
        except ConformanceError as err:
            failures.append(str(err))
    if failures:
        raise ConformanceError(f"{algo.__name__} ({getattr(algo, 'name', '?')}) fails "
                               f"{len(failures)} check(s):\n" + "\n".join(failures))


def _raise(algo: type[Algorithm], what: str, errors: list[str]) -> None:
    if errors:
        raise ConformanceError(f"{getattr(algo, 'name', algo.__name__)}: {what}: "
                               + "; ".join(errors))
