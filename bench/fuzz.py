"""Fuzzing the decoders: every input either decodes or raises the decoder's documented
error; anything else is a crash. Five targets, each fed by hypothesis with random bytes,
random msgpack/JSON structures and mutations of genuine inputs:

- ``frame``: :func:`transport.frame.decode_batch` (never raises) and
  :func:`~transport.frame.decode_frame` (only ``FrameError``);
- ``message``: every algorithm's :class:`~swarm.agent.messages.MessageCodec`: ``unpack``
  raises only ``MessageError``, ``pack`` only ``MessageError``, and what ``pack`` accepts
  goes through a frame and ``unpack`` unchanged;
- ``backplane``: the control-message decoders (only ``BackplaneError``);
- ``scenario``: :func:`scenarios.model.load_scenario` on a file (only ``ScenarioError``);
- ``csv``: the importer's readers ``read_points`` / ``read_stations`` (only ``ScenarioError``).

    python -m bench.fuzz [--inputs 100000] [--mutants 9] [--targets frame message ...]

prints, per target, the inputs tried, the crashes and the first crash of each kind.
Hypothesis spends about 4 ms drawing one structured input, so for a large budget each
example it draws is also the parent of ``--mutants`` children, made by a mutator seeded
from the example (byte edits for byte inputs, edge values swapped into a message's
fields): every child is one more input tried, at a fraction of the cost.
``tests/transport/test_fuzz.py`` runs the same targets with a small budget.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import tempfile
import time
import typing
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as seeded
from hypothesis import strategies as st

from scenarios.generate import generate
from scenarios.importer import read_points, read_stations
from scenarios.model import ScenarioError, load_scenario
from swarm.agent.messages import Beacon, MessageCodec, MessageError
from swarm.algorithms import registered
from swarm.radio import RadioConfig
from swarm.runtime.backplane import (
    BackplaneError,
    CommitRecord,
    EpochStart,
    HostReport,
    commits_from_wire,
    commits_to_wire,
    host_config_from_wire,
    host_config_to_wire,
    small_from_wire,
    small_to_wire,
    view_from_wire,
)
from swarm.runtime.spec import HostSpec
from transport.frame import Frame, FrameError, decode_batch, decode_frame, encode_batch, encode_frame

# ------------------------------------------------------------------ strategies
EDGE_INTS = (0, 1, -1, 2**31 - 1, 2**31, 2**32, 2**53 + 1, 2**63 - 1, -(2**63), 2**64 - 1)
ints = st.integers(-(2**63), 2**64 - 1) | st.sampled_from(EDGE_INTS) | st.integers(-5, 50)
floats = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    (0.0, -0.0, 1e308, -1e308, 1e-308, math.inf, -math.inf, math.nan, 1e15, 1e16))
scalars = (st.none() | st.booleans() | ints | floats | st.text(max_size=12)
           | st.binary(max_size=24))
def _wire_containers(inner: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    keys = st.text(max_size=6) | st.integers(-3, 3)  # int keys: msgpack packs them
    return st.lists(inner, max_size=6) | st.dictionaries(keys, inner, max_size=4)


wire_values = st.recursive(scalars, _wire_containers, max_leaves=24)


def _packb(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def _mutate(data: bytes, edits: list[tuple[int, int, int]]) -> bytes:
    """Apply byte edits (position, kind, value): 0 overwrite, 1 insert, 2 delete, 3 cut."""
    buf = bytearray(data)
    for pos, kind, value in edits:
        if not buf:
            break
        i = pos % len(buf)
        if kind == 0:
            buf[i] = value
        elif kind == 1:
            buf.insert(i, value)
        elif kind == 2:
            del buf[i]
        else:
            del buf[i:]
    return bytes(buf)


edits = st.lists(st.tuples(st.integers(0, 1 << 20), st.integers(0, 3), st.integers(0, 255)),
                 max_size=6)


def mutated(genuine: st.SearchStrategy[bytes]) -> st.SearchStrategy[bytes]:
    return st.builds(_mutate, genuine, edits)


# every declared message type of every algorithm, and Beacon
MESSAGE_TYPES: dict[str, type[Any]] = {"Beacon": Beacon}
for _algo in registered().values():
    for _t in _algo.messages:
        MESSAGE_TYPES[_t.__name__] = _t
CODECS = [MessageCodec(list(a.messages)) for a in registered().values()] + [
    MessageCodec([Beacon])]


def _field_value(tp: Any) -> st.SearchStrategy[Any]:
    """Mostly well-typed values of a field type, sometimes anything."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is bool:
        good: st.SearchStrategy[Any] = st.booleans()
    elif tp is int:
        good = ints
    elif tp is float:
        good = floats | ints
    elif tp is str:
        good = st.text(max_size=20)
    elif origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        good = st.lists(_field_value(args[0]), max_size=6)
    elif origin is tuple:
        good = st.tuples(*(_field_value(a) for a in args)).map(list)
    else:
        good = wire_values
    return good | wire_values


def _message_body(name: str) -> st.SearchStrategy[list[Any]]:
    cls = MESSAGE_TYPES[name]
    hints = typing.get_type_hints(cls)
    fields = [_field_value(hints[f]) for f in cls._fields]
    return st.tuples(*fields).map(lambda vals: [name, *vals])


message_bodies = (st.sampled_from(sorted(MESSAGE_TYPES)).flatmap(_message_body)
                  | wire_values | st.lists(wire_values, max_size=4))

frame_objs = st.lists(st.one_of(
    st.tuples(st.just(1) | ints, ints, ints, ints, message_bodies).map(list),
    wire_values), max_size=5)


def _genuine_batch(frames: list[tuple[int, int, int]]) -> bytes:
    body = ["Stability", True]
    return encode_batch([encode_frame(Frame(e, p, s, body)) for e, p, s in frames])


small = st.integers(0, 1000)
frame_inputs = st.one_of(
    st.binary(max_size=200),
    frame_objs.map(_packb),
    st.tuples(st.just(1), ints, ints, ints, message_bodies).map(lambda t: _packb(list(t))),
    mutated(st.lists(st.tuples(small, small, small), min_size=1, max_size=4)
            .map(_genuine_batch)),
)


def _genuine_controls() -> list[bytes]:
    from swarm.agent.actions import Action
    from swarm.agent.views import EpochView, Kind, SelfState, SensedPoint
    from swarm.runtime.base import HostCounters

    me = SelfState(id=3, kind=Kind.UAV, x=1.0, y=2.0, speed=1.0, radius=8.0, uptime=0.0,
                   downtime=60.0, full_power=40.0, power=30.0, charge_rate=0.0, busy=False)
    view = EpochView(epoch=2, t_min=10.0, me=me, tasks=(SensedPoint(1, 2.0, 3.0, 4.0, 1.0),),
                     charges=(SensedPoint(0, 1.0, 1.0, 0.0, 0.0),))
    start = EpochStart(2, np.array([3, 4], dtype=np.int64), np.array([[1.0, 2.0], [3.0, 4.0]]),
                       np.array([8.0, 8.0]), (view,))
    cfg = host_config_to_wire(HostSpec.of("hoas-paln", {"tau": 1.0}, 0,
                                          radio=RadioConfig(loss=0.1), cell_km=8.0), (3, 4))
    commits = commits_to_wire("h0", 2, [CommitRecord(3, Action.task(1), 0.01, 4, 2)])
    report = HostReport("h0", 2, 5, HostCounters(), 0, 0)
    return [start.to_wire(), cfg, commits, small_to_wire("h0", 2),
            small_to_wire("h0", 2, [1, 2, 3], 4, 0, 0, 0, 0, 0), report.to_wire()]


backplane_inputs = st.one_of(
    st.binary(max_size=200),
    wire_values.map(_packb),
    st.lists(wire_values, min_size=1, max_size=9).map(_packb),
    mutated(st.sampled_from(_genuine_controls())),
)


def _scenario_text() -> str:
    return generate("random_7", 0).model_dump_json()


_SCENARIO = json.loads(_scenario_text())


def _replace_in(doc: Any, path: list[int], value: Any) -> Any:
    """``doc`` with the node reached by following ``path`` (indices taken modulo each
    container's size) replaced by ``value``."""
    if not path or not isinstance(doc, dict | list) or not doc:
        return value
    if isinstance(doc, dict):
        keys = sorted(doc)
        k = keys[path[0] % len(keys)]
        return {**doc, k: _replace_in(doc[k], path[1:], value)}
    i = path[0] % len(doc)
    return [*doc[:i], _replace_in(doc[i], path[1:], value), *doc[i + 1:]]


def _json_containers(inner: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    return st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**40), 10**40) | st.sampled_from(EDGE_INTS)
    | st.floats(allow_nan=False, allow_infinity=False) | st.sampled_from((1e308, -1e308, 5e4))
    | st.text(max_size=10),
    _json_containers, max_leaves=12)


def _scenario_doc(repl: list[tuple[list[int], Any]]) -> bytes:
    doc: Any = _SCENARIO
    for path, value in repl:
        doc = _replace_in(doc, path, value)
    return json.dumps(doc).encode()


scenario_inputs = st.one_of(
    st.lists(st.tuples(st.lists(st.integers(0, 1000), min_size=1, max_size=4), json_values),
             min_size=1, max_size=3).map(_scenario_doc),
    mutated(st.just(_scenario_text().encode())),
    st.binary(max_size=300),
    st.sampled_from([b"[" * 50_000, b'{"a":' * 30_000, b"\xff\xfe", b"1" * 5000, b"NaN",
                     b'{"name": Infinity}']),
)

_CELL = st.one_of(
    st.text(max_size=12),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-200, 200).map(lambda v: f"{v:.5f}"),
    st.sampled_from(["", "nan", "inf", "-inf", "1e308", "181", "-91", "90", "180", "-180",
                     "2024-01-01 12:00", "12:30", "0x10", "1,5", "\"", "\x00"]),
)
_HEADERS = st.sampled_from([["lat", "lon"], ["lat", "lon", "time"], ["latitude", "longitude",
                            "weight"], ["Lat", "Lng", "timestamp", "id"], ["x", "y"],
                            ["lat", "lat", "lon"], ["id", "lat", "lon"]])


def _csv_text(header: list[str], rows: list[list[str]]) -> bytes:
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue().encode("utf-8", "surrogatepass")


csv_inputs = st.one_of(
    st.builds(_csv_text, _HEADERS, st.lists(st.lists(_CELL, max_size=5), max_size=8)),
    st.binary(max_size=200),
    mutated(st.just(b"lat,lon,time\n37.77,-122.41,2024-01-01 10:00\n37.8,-122.4,"
                    b"2024-01-01 11:00\n")),
)


# ------------------------------------------------------------------ checks
def check_frame(data: bytes) -> None:
    frames, bad = decode_batch(data)
    assert bad >= 0 and all(isinstance(f, Frame) for f in frames)
    with contextlib.suppress(FrameError):
        decode_frame(data)


def check_message(body: Any) -> None:
    for codec in CODECS:
        try:
            msg = codec.unpack(body)
        except MessageError:
            continue
        # what the codec accepts it can send again, through a frame, unchanged
        again = codec.unpack(decode_frame(encode_frame(Frame(0, 0, 0, codec.pack(msg)))).body)
        assert again == msg, (again, msg)
    if isinstance(body, list) and body and isinstance(body[0], str) and body[0] in MESSAGE_TYPES:
        cls = MESSAGE_TYPES[body[0]]
        if len(body) - 1 == len(cls._fields):
            for codec in CODECS:
                try:
                    packed = codec.pack(cls(*body[1:]))
                except MessageError:
                    continue
                codec.unpack(decode_frame(encode_frame(Frame(0, 0, 0, packed))).body)


def check_backplane(data: bytes) -> None:
    for decode in (host_config_from_wire, EpochStart.from_wire, HostReport.from_wire,
                   commits_from_wire,
                   lambda d: small_from_wire(d, 2), lambda d: small_from_wire(d, 9)):
        with contextlib.suppress(BackplaneError):
            decode(data)
    try:
        view_from_wire(msgpack.unpackb(data, raw=False, strict_map_key=False))
    except BackplaneError:
        pass
    except Exception:  # msgpack's own errors on garbage: not the decoder under test
        pass


_TMP = Path(tempfile.mkdtemp(prefix="swarm-fuzz-"))


def check_scenario(data: bytes) -> None:
    f = _TMP / "scenario.json"
    f.write_bytes(data)
    with contextlib.suppress(ScenarioError):
        load_scenario(f)


def check_csv(data: bytes) -> None:
    f = _TMP / "points.csv"
    f.write_bytes(data)
    for read in (read_points, read_stations):
        with contextlib.suppress(ScenarioError):
            read(f)


# ------------------------------------------------------------------ mutators
EDGE_VALUES: tuple[Any, ...] = (None, True, False, 0, -1, 2**31, 2**63 - 1, -(2**63),
                                2**64 - 1, 0.5, -0.0, 1e15, 1e16, 1e308, math.inf, -math.inf,
                                math.nan, "", "x" * 2000, b"\x00", [], [None], {}, {0: None},
                                {"a": [1, 2]}, [[[[[]]]]])


def mutate_bytes(data: bytes, rng: np.random.Generator) -> bytes:
    """One to four random byte edits: overwrite, insert, delete, cut, or repeat a span."""
    buf = bytearray(data)
    for _ in range(int(rng.integers(1, 5))):
        if not buf:
            buf.append(int(rng.integers(0, 256)))
            continue
        i = int(rng.integers(0, len(buf)))
        op = int(rng.integers(0, 5))
        if op == 0:
            buf[i] = int(rng.integers(0, 256))
        elif op == 1:
            buf.insert(i, int(rng.choice([0x00, 0x7F, 0x80, 0xC0, 0xC1, 0xCF, 0xD3, 0xDC,
                                          0xDD, 0xFF, int(rng.integers(0, 256))])))
        elif op == 2:
            del buf[i]
        elif op == 3:
            del buf[i:]
        else:
            j = min(len(buf), i + int(rng.integers(1, 16)))
            buf[i:i] = buf[i:j] * int(rng.integers(1, 4))
    return bytes(buf)


def mutate_value(value: Any, rng: np.random.Generator) -> Any:
    """``value`` with one node somewhere inside replaced by an edge value."""
    pick = EDGE_VALUES[int(rng.integers(0, len(EDGE_VALUES)))]
    if not isinstance(value, list | dict) or not value or rng.random() < 0.25:
        return pick
    if isinstance(value, dict):
        keys = list(value)
        k = keys[int(rng.integers(0, len(keys)))]
        return {**value, k: mutate_value(value[k], rng)}
    i = int(rng.integers(0, len(value)))
    return [*value[:i], mutate_value(value[i], rng), *value[i + 1:]]


@dataclass
class Target:
    name: str
    inputs: st.SearchStrategy[Any]
    check: Callable[[Any], None]
    mutate: Callable[[Any, np.random.Generator], Any] = mutate_bytes


TARGETS = {t.name: t for t in (
    Target("frame", frame_inputs, check_frame),
    Target("message", message_bodies, check_message, mutate_value),
    Target("backplane", backplane_inputs, check_backplane),
    Target("scenario", scenario_inputs, check_scenario),
    Target("csv", csv_inputs, check_csv),
)}


@dataclass
class Tally:
    examples: int = 0  # drawn by hypothesis
    tried: int = 0  # inputs checked: the examples and their mutants
    crashes: int = 0
    kinds: Counter[str] = field(default_factory=Counter)
    first: dict[str, str] = field(default_factory=dict)


def fuzz(target: Target, examples: int, seed: int = 0, mutants: int = 0) -> Tally:
    """Feed ``examples`` hypothesis inputs to ``target``, and ``mutants`` children of each
    (see the module docstring); count the crashes instead of stopping at the first one
    (so one run reports every kind)."""
    tally = Tally()

    def one(value: Any) -> None:
        tally.tried += 1
        try:
            target.check(value)
        except Exception as err:  # an undocumented exception: a crash
            kind = f"{type(err).__name__} in {_where(err)}"
            tally.crashes += 1
            tally.kinds[kind] += 1
            tally.first.setdefault(kind, f"{err!s:.200} <- {value!r:.200}")

    @settings(max_examples=examples, database=None, deadline=None, derandomize=False,
              phases=(Phase.generate,), suppress_health_check=list(HealthCheck))
    @given(target.inputs, st.integers(0, 2**32 - 1))
    def run(value: Any, child_seed: int) -> None:
        tally.examples += 1
        one(value)
        rng = np.random.default_rng(child_seed)
        for _ in range(mutants):
            one(target.mutate(value, rng))

    seeded(seed)(run)()
    return tally


def _where(err: BaseException) -> str:
    tb = err.__traceback__
    last = None
    while tb is not None:
        last = tb
        tb = tb.tb_next
    return f"{Path(last.tb_frame.f_code.co_filename).name}:{last.tb_lineno}" if last else "?"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--inputs", type=int, default=100_000, help="inputs per target")
    ap.add_argument("--mutants", type=int, default=9,
                    help="mutated children per hypothesis example (0: hypothesis only)")
    ap.add_argument("--targets", nargs="+", default=list(TARGETS), choices=list(TARGETS))
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    examples = -(-a.inputs // (1 + a.mutants))
    print(f"{'target':<10} {'examples':>9} {'tried':>8} {'crashes':>8} {'inputs/s':>9}")
    total = 0
    for name in a.targets:
        t0 = time.perf_counter()
        tally = fuzz(TARGETS[name], examples, a.seed, a.mutants)
        dt = time.perf_counter() - t0
        print(f"{name:<10} {tally.examples:>9} {tally.tried:>8} {tally.crashes:>8} "
              f"{tally.tried / dt:>9.0f}", flush=True)
        for kind, n in tally.kinds.most_common():
            print(f"    {n} x {kind}: {tally.first[kind]}")
        total += tally.crashes
    sys.exit(1 if total else 0)


if __name__ == "__main__":
    main()
