"""A stock Zenoh subscriber (plain eclipse-zenoh + msgpack, as in docs/transport.md) can
watch a run's radio traffic: it sees every frame the run put on the transport (a standing
frame once), in the documented format."""

from __future__ import annotations

import threading

import msgpack
import pytest
import zenoh

from tools.runs.single import RunSpec, run_once
from transport.zenoh_transport import free_tcp_endpoint


@pytest.mark.slow
def test_a_plain_zenoh_subscriber_sees_every_radio_frame_of_a_run() -> None:
    endpoint = free_tcp_endpoint()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", f'["{endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    seen: list[tuple[int, int, int]] = []
    lock = threading.Lock()
    changed = threading.Condition(lock)

    def show(sample: zenoh.Sample) -> None:  # the documented few lines, counting instead
        batch, host, _tag = msgpack.unpackb(sample.payload.to_bytes())  # signed by `host`
        assert isinstance(host, str) and host
        for version, epoch, phase, sender, _clock, body, *standing in msgpack.unpackb(batch):
            assert version == 2 and len(standing) <= 1
            assert (isinstance(body, list) and isinstance(body[0], str)) or (
                standing and body is None)
            with changed:
                seen.append((epoch, phase, sender))
                changed.notify_all()

    with zenoh.open(conf) as session:
        sub = session.declare_subscriber("swarm/stock/radio/**", show)
        res = run_once(RunSpec(scenario="random_10", seed=1, limit_time=20, transport="zenoh",
                               connect=endpoint, run_id="stock"))
        sent = res["frames"]["frames_wire"]
        with changed:  # delivery to this subscriber may trail the run's own end a little
            changed.wait_for(lambda: len(seen) >= sent, timeout=20)
        sub.undeclare()
    assert sent > 0 and len(seen) == sent < res["frames"]["frames_sent"]
    assert len(set(seen)) == sent  # one frame per sender and phase
