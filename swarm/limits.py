"""The input limits of the emulator, in one place (documented in ``docs/model.md``, "Limits").

Every bound here keeps a value inside what the arrays, the msgpack wire format and
the machine can hold: ids fit a signed 32-bit integer (and so every int64 array and
msgpack int), lengths and times stay far from float overflow (a radius of ``1e308``
squares to infinity and turns the coupling metric into NaN), and a run's size is
refused up front when it would exhaust memory instead of being OOM-killed halfway.
"""

from __future__ import annotations

import math
from typing import Any

#: agent, task point and charge point ids: ``0 <= id < 2**31``
MAX_ID = 2**31 - 1
#: area width and height, coordinates, radii and distances: at most this many km
#: (more than the Earth's circumference, 40,075 km)
MAX_KM = 50_000.0
#: uptime, downtime, interval and mission length: at most this many minutes (~19 years)
MAX_MINUTES = 1e7
#: agent speed: at most this many km per minute (orbital speed is ~470 km/min)
MAX_SPEED_KM_PER_MIN = 1_000.0
#: full power, power, task cost: km of flight; charge rate: km per minute
MAX_ENERGY_KM = 1e7
#: task weight (an importance factor)
MAX_WEIGHT = 1e6
#: radio latency and jitter, milliseconds (a phase waits at most its timeout anyway)
MAX_LATENCY_MS = 60_000.0
#: epochs of one run (decision times ``t * interval < limit_time``)
MAX_EPOCHS = 100_000
#: a scenario's name: 1 to this many characters, none of them a control character (it is
#: printed to terminals, tables and pages: an escape sequence or a newline in it would
#: repaint a terminal or forge a line)
MAX_NAME_CHARS = 200
#: agents of one run: 100,000 agents' per-epoch state and metrics fit in a few GB
MAX_AGENTS = 100_000
#: task points and charge points of one scenario (each kind): counted before the document
#: is validated, so a file of millions of points is refused in a second, not parsed for
#: minutes into gigabytes
MAX_TASKS = 100_000
MAX_CHARGES = 100_000
#: a scenario file's size, checked before it is read: 100,000 agents and as many task and
#: charge points take about 60 MB of JSON
MAX_SCENARIO_BYTES = 256 * 1024 * 1024
#: a radio file's size (its lists of partitions and failures are the only long part)
MAX_RADIO_BYTES = 16 * 1024 * 1024
#: message phases per epoch: the default cap of an epoch, and the most a run may set
DEFAULT_MAX_PHASES = 1000
MAX_PHASES = 100_000
#: how long a phase waits for a missing frame (seconds of wall time): the default, and at
#: most (10 minutes)
DEFAULT_PHASE_TIMEOUT_S = 2.0
MAX_PHASE_TIMEOUT_S = 600.0
#: how long a world waits for its agent hosts to join, and a host for a world to admit it
#: (seconds of wall time): the default, and at most (a day)
DEFAULT_JOIN_TIMEOUT_S = 60.0
MAX_JOIN_TIMEOUT_S = 86_400.0
#: --agent-cpu-scale: below this factor
MAX_CPU_SCALE = 1e6
#: --hop-us: the causal clock's per-hop cost, below this many seconds
MAX_HOP_S = 1e3
#: the longest decision deadline (seconds of emulated time: a day)
MAX_DEADLINE_S = 86_400.0
#: the slowest a networked run may hold its frames, in multiples of their emulated delay
MAX_TIME_SCALE = 1_000.0
#: the networked runtimes' default time scale: frames are not held for their emulated
#: delays (docs/latency.md says why)
DEFAULT_TIME_SCALE = 0.0
#: a bound's integral solve: its time limit, at most this many seconds (a day)
MAX_SOLVE_S = 86_400.0
#: episodes of one training (``swarm train --episodes``; the quick set's trainings take
#: hundreds): 10^14 was taken and trained for ever
MAX_EPISODES = 1_000_000
#: agent-epochs of one run: the trajectory keeps one row per agent per epoch
#: (about 150 bytes each in memory), so 10^7 rows are ~1.5 GB
MAX_AGENT_EPOCHS = 10_000_000


def check_finite(name: str, value: Any, lo: float, hi: float) -> float:
    """``value`` as a float if it is finite and in ``[lo, hi]``; else a ValueError naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be a number, got {value!r:.40}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    if not lo <= v <= hi:
        raise ValueError(f"{name} {v:g} is outside [{lo:g}, {hi:g}]")
    return v


def check_join_timeout(value: float) -> float:
    """``value`` if it is a join timeout (``--join-timeout``: > 0 and at most
    :data:`MAX_JOIN_TIMEOUT_S` seconds; NaN and infinity are not); else a ValueError."""
    if not 0 < value <= MAX_JOIN_TIMEOUT_S:
        raise ValueError(f"--join-timeout must be > 0 and at most {MAX_JOIN_TIMEOUT_S:g} "
                         f"seconds, got {value}")
    return value


def check_id(name: str, value: Any) -> int:
    """``value`` if it is an int id in ``[0, MAX_ID]``; else a ValueError naming it."""
    if type(value) is not int:
        raise ValueError(f"{name} must be an integer, got {value!r:.40}")
    if not 0 <= value <= MAX_ID:
        raise ValueError(f"{name} {str(value)[:40]} is outside [0, {MAX_ID}]")
    return value


def check_radio(radio: Any, where: str = "radio") -> None:
    """Check a :class:`~swarm.radio.RadioConfig`'s numbers against the limits above:
    latency and jitter finite and at most ``MAX_LATENCY_MS``, every agent id and epoch of
    its partitions and failures an id, every region coordinate finite and within
    ``MAX_KM``. Raises ValueError naming the field."""
    check_finite(f"{where}.latency_ms", radio.latency_ms, 0.0, MAX_LATENCY_MS)
    check_finite(f"{where}.jitter_ms", radio.jitter_ms, 0.0, MAX_LATENCY_MS)
    for k, p in enumerate(radio.partitions):
        w = f"{where}.partitions[{k}]"
        check_id(f"{w}.from_epoch", p.from_epoch)
        check_id(f"{w}.to_epoch", p.to_epoch)
        for j, a in enumerate(p.agents or ()):
            check_id(f"{w}.agents[{j}]", a)
        for j, c in enumerate(p.region or ()):
            check_finite(f"{w}.region[{j}]", c, -MAX_KM, MAX_KM)
    for k, f in enumerate(radio.failures):
        w = f"{where}.failures[{k}]"
        check_id(f"{w}.agent", f.agent)
        check_id(f"{w}.from_epoch", f.from_epoch)
        check_id(f"{w}.to_epoch", f.to_epoch)


def epoch_count(interval: float, limit_time: float) -> int:
    """How many decision epochs ``t * interval < limit_time`` has, computed without building
    them; raises ValueError with the figure when it exceeds ``MAX_EPOCHS``."""
    n = limit_time / interval
    if not math.isfinite(n) or n > MAX_EPOCHS:
        raise ValueError(
            f"{limit_time:g} min at an interval of {interval:g} min is {n:.3g} epochs; "
            f"the limit is {MAX_EPOCHS:,} (raise --interval or lower --limit-time)")
    return max(1, math.ceil(n - 1e-9))


def epoch_times(interval: float, limit_time: float) -> list[float]:
    """The decision times of a run, ``k * interval`` below LimitTime: the one rule the run,
    the learning environment, the bound, the exact search and the hindsight planner share
    (raises as :func:`epoch_count` for too many)."""
    n = epoch_count(interval, limit_time)
    return [k * interval for k in range(n) if k * interval < limit_time]


def check_run_size(agents: int, epochs: int, processes: int, remote_hosts: int = 0) -> None:
    """Refuse a run whose agent count, agent-epochs or host processes exceed the limits
    (``processes`` and ``remote_hosts`` together at most the number of agents: a host
    without an agent would be waited for and never needed), with the figure and the
    limit."""
    if agents > MAX_AGENTS:
        raise ValueError(f"the scenario has {agents:,} agents; the limit is {MAX_AGENTS:,}")
    if agents * epochs > MAX_AGENT_EPOCHS:
        raise ValueError(
            f"{agents:,} agents x {epochs:,} epochs is {agents * epochs:,} agent-epochs; the "
            f"limit is {MAX_AGENT_EPOCHS:,} (fewer epochs: raise --interval or lower "
            f"--limit-time)")
    if processes > max(agents, 1):
        raise ValueError(f"--processes {processes} exceeds the number of agents ({agents}): "
                         f"at most one host process per agent")
    if processes + remote_hosts > max(agents, 1):
        given = (f"--remote-hosts {remote_hosts}" if not processes else
                 f"--processes {processes} with --remote-hosts {remote_hosts}")
        raise ValueError(f"{given} exceeds the number of agents ({agents}): at most one "
                         f"host per agent")
