"""Property-based tests of the decoders (the same targets as ``bench/fuzz.py``, with a CI
budget): every input decodes or raises the decoder's documented error, never anything else.
"""

from __future__ import annotations

from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings

from bench.fuzz import TARGETS, fuzz, message_bodies
from swarm.agent.messages import MessageCodec, MessageError
from swarm.algorithms import registered
from transport.frame import Frame, decode_frame, encode_frame

CI = settings(max_examples=60, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(TARGETS))
def test_every_fuzzed_input_decodes_or_raises_the_documented_error(name: str) -> None:
    tally = fuzz(TARGETS[name], examples=100, seed=1, mutants=4)
    assert (tally.examples, tally.tried) == (100, 500)
    assert tally.crashes == 0, tally.first


@pytest.mark.slow
@CI
@given(message_bodies)
def test_a_body_the_codec_accepts_survives_the_wire_unchanged(body: Any) -> None:
    for algo in registered().values():
        codec = MessageCodec(list(algo.messages))
        try:
            msg = codec.unpack(body)
        except MessageError:
            continue
        wire = decode_frame(encode_frame(Frame(1, 2, 3, codec.pack(msg))))
        assert codec.unpack(wire.body) == msg


def test_the_fuzzer_counts_a_crash_instead_of_stopping() -> None:
    from hypothesis import strategies as st

    from bench.fuzz import Target

    def fragile(v: int) -> None:
        if v % 2:
            raise OverflowError("odd")

    tally = fuzz(Target("toy", st.integers(0, 1000), fragile), examples=50)
    assert tally.tried == 50 and 0 < tally.crashes < 50
    assert [k.split(":")[0] for k in tally.kinds] == ["OverflowError in test_fuzz.py"]
