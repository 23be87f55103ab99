"""A hostile publisher against a live networked run: a second Zenoh session without the
run key connects to the run's router (started first, as `swarm router`) and publishes
random bytes, wrong-schema frames, genuine frames re-signed with a wrong key (and edited:
busy beacons, NaN positions, future epochs), forged control messages (everyone stays,
stop), replays of genuine frames, and a flood of 10^5 frames for future epochs. The
schedule digest equals the clean run's, the rejections are counted, and the run's
resident memory (world and host processes, peak) stays within the receivers' inbox bounds
of the clean run's."""

from __future__ import annotations

import contextlib
import json
import os
import queue
import subprocess
import threading
from pathlib import Path
from typing import Any

import msgpack
import pytest
import zenoh

from swarm.agent.actions import Action
from swarm.runtime.backplane import CommitRecord, commits_to_wire, small_to_wire
from tests.helpers import SWARM, stop_processes
from transport.auth import new_key, seal, signer_key
from transport.frame import Frame, decode_batch, encode_batch, encode_frame
from transport.zenoh_transport import MAX_INBOX_BYTES, free_tcp_endpoint

pytestmark = pytest.mark.slow

RUN = "hostile"
FLOOD = 100_000


def _rss_kb(pid: int, field: str = "VmHWM") -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def _children(pid: int) -> set[int]:
    kids: set[int] = set()
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            text = Path(f"/proc/{pid}/task/{task}/children").read_text()
            kids.update(int(k) for k in text.split())
    except OSError:
        pass
    return kids


def _run(tmp: Path, name: str, attack: bool) -> tuple[dict[str, Any], int, Any]:
    """One run as a subprocess; the peak resident memory of it and its hosts, in kB.

    The run's router is started first and Mallory's subscription is declared on it before
    the world starts: the run takes about a second, and a Mallory that connected to a
    world's own router once it listened could retry its way in after the run had ended
    (it heard nothing, seen on a fast machine)."""
    endpoint = free_tcp_endpoint()
    out = tmp / name
    router = subprocess.Popen([*SWARM, "router", "--listen", endpoint],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    world = None
    mallory = None
    try:
        assert router.stderr is not None
        line = router.stderr.readline()  # (it says so once it listens)
        assert "listening on" in line, line + router.stderr.read()[-3000:]
        mallory = Mallory(endpoint) if attack else None
        world = subprocess.Popen([*SWARM, "run", "random_10", "--seed", "1", "--limit-time",
                                  "120", "--processes", "2", "--connect", endpoint, "--run-id",
                                  RUN, "--key-file", str(tmp / f"{name}.key"), "--quiet",
                                  "--out", str(out)],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        peak: dict[int, int] = {}
        while True:  # sample the peaks (VmHWM only grows) until the world exits
            for pid in {world.pid, *_children(world.pid)}:
                peak[pid] = max(peak.get(pid, 0), _rss_kb(pid))
            try:
                world.wait(timeout=0.25)
                break
            except subprocess.TimeoutExpired:
                continue
    finally:
        if mallory is not None:
            mallory.close()
        stop_processes((world, router))
        err = world.communicate(timeout=30)[1] if world is not None else ""
        router.communicate(timeout=30)
    assert world.returncode == 0, err[-3000:]
    return json.loads((out / "result.json").read_text()), sum(peak.values()), mallory


class Mallory:
    """A plain Zenoh client on the run's router, without the key."""

    def __init__(self, endpoint: str) -> None:
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("connect/timeout_ms", "30000")
        self.session = zenoh.open(conf)
        self.wrong = signer_key(new_key(), "h0")
        self.heard: queue.Queue[tuple[str, bytes] | None] = queue.Queue(maxsize=10_000)
        self.sent = 0
        self.flooded = 0
        self._stop = threading.Event()
        self.sub = self.session.declare_subscriber(f"swarm/{RUN}/**", self._on)
        self.worker = threading.Thread(target=self._work, daemon=True)
        self.worker.start()

    def _on(self, sample: Any) -> None:  # a Zenoh thread: hand over, never block
        with contextlib.suppress(queue.Full):
            self.heard.put_nowait((str(sample.key_expr), sample.payload.to_bytes()))

    def _put(self, key: str, data: bytes) -> None:
        self.session.put(key, data)
        self.sent += 1

    def _work(self) -> None:
        genuine: list[tuple[str, bytes]] = []
        flood_done = False
        while not self._stop.is_set():
            item = self.heard.get()
            if item is None:
                return
            key, wire = item
            try:
                payload, signer, _tag = msgpack.unpackb(wire)
                assert isinstance(payload, bytes) and isinstance(signer, str)
            except Exception:
                continue  # ours
            if signer.startswith("mallory"):
                continue
            if "/radio/" in key:
                frames, _ = decode_batch(payload)
                if not frames:
                    continue
                genuine.append((key, wire))
                for batch in (
                        [Frame(f.epoch, f.phase, f.sender, _busy(f.body), f.clock) for f in frames],
                        [Frame(f.epoch, f.phase, f.sender, ["Beacon", f.sender, 1, float("nan"),
                                                            float("nan")], f.clock)
                         for f in frames],
                        [Frame(f.epoch + 1, 0, f.sender, f.body, f.clock) for f in frames]):
                    raw = encode_batch([encode_frame(f) for f in batch])
                    self._put(key, seal(self.wrong, key, RUN, signer, raw))  # re-signed
                    self._put(key, raw)  # unsigned, as before authentication
                self._put(key, os.urandom(64))
                self._put(key, msgpack.packb({"not": "a frame"}))
                self._put(key, msgpack.packb([b"\x90", "mallory", b"\x00" * 16]))
                if len(genuine) > 20:
                    self._put(*genuine[-20])  # a replay of a genuine batch
                if not flood_done and frames[0].epoch >= 2:
                    flood_done = True
                    f = frames[0]
                    for i in range(FLOOD):  # valid-looking frames for future epochs
                        raw = encode_batch([encode_frame(
                            Frame(f.epoch + 1 + i % 50, i % 7, f.sender, f.body, f.clock))])
                        self._put(key, seal(self.wrong, key, RUN, signer, raw))
                        self.flooded += 1
            elif key.endswith("/ctl/go"):
                (epoch,) = msgpack.unpackb(payload)
                stay = commits_to_wire("h0", epoch, [
                    CommitRecord(a, Action.stay(), 0.0, 0, 0) for a in range(200)])
                commit = f"swarm/{RUN}/ctl/commit"
                self._put(commit, seal(self.wrong, commit, RUN, "h0", stay))
                self._put(commit, stay)
                stop = f"swarm/{RUN}/ctl/stop"
                self._put(stop, seal(signer_key(new_key(), "world"), stop, RUN, "world",
                                     small_to_wire()))
                self._put(stop, small_to_wire())
                for what in ("end", "go"):
                    k = f"swarm/{RUN}/ctl/{what}"
                    self._put(k, seal(self.wrong, k, RUN, "world", small_to_wire(epoch + 1)))

    def close(self) -> None:
        self._stop.set()
        with contextlib.suppress(queue.Full):
            self.heard.put_nowait(None)
        self.worker.join(timeout=30)
        self.sub.undeclare()
        self.session.close()


def _busy(body: Any) -> Any:
    return [*body[:-1], True] if isinstance(body, list) and body else body


def test_a_hostile_publisher_changes_nothing_and_memory_stays_bounded(tmp_path: Path) -> None:
    clean, clean_kb, _ = _run(tmp_path, "clean", attack=False)
    hit, hit_kb, mallory = _run(tmp_path, "attacked", attack=True)
    print(f"hostile: sent {mallory.sent} (flood {mallory.flooded}); rejected "
          f"{hit['frames']['frames_rejected']} vs clean {clean['frames']['frames_rejected']}; "
          f"peak RSS "
          f"{hit_kb / 1024:.1f} MB vs clean {clean_kb / 1024:.1f} MB; digest "
          f"{hit['schedule_digest'][:12]}; inbox / congestion drops "
          f"{sum(e.get('transport_dropped', 0) for e in hit['epochs'])}")
    assert mallory.sent > 1000 and mallory.flooded == FLOOD, (mallory.sent, mallory.flooded)
    assert hit["schedule_digest"] == clean["schedule_digest"]
    assert hit["tasks_completed"] == clean["tasks_completed"]
    # rejected counts failed authentication and validation only: a clean run rejects
    # nothing, so every rejection of the attacked run is the attacker's, and each of its
    # payloads reaches at most the world and the two hosts. How many are rejected at all is
    # the machine's: Zenoh's congestion control (at the publisher: it puts 10^5 frames as
    # fast as it can) and the receivers' bounded inboxes drop what the machine cannot take
    # in, and what it sends after the last epoch reaches nobody (seen: 82,220-99,123
    # rejected of 100,174-152,972 sent). That nothing was taken is the digest above.
    assert clean["frames"]["frames_rejected"] == 0, clean["frames"]
    rejected = hit["frames"]["frames_rejected"]
    assert 0 < rejected <= 3 * mallory.sent, (hit["frames"], mallory.sent)
    assert sum(e.get("control_forged", 0) for e in hit["epochs"]) == 0  # nobody held a key
    # memory stays within the bounds of the receivers' inboxes (MAX_INBOX_BYTES in each of
    # the world and the two hosts, counting the samples' objects as well as their payload),
    # which hold the flood until it is rejected: 42-62 MB more peak RSS than the clean run,
    # seen here (24 Dec 2026), 20-22 MB in each of the two processes that subscribe to the
    # flooded cell. (Before the router came first, Mallory mostly came in after the run and
    # this read 2-4 MB.)
    assert hit_kb - clean_kb < 3 * MAX_INBOX_BYTES // 1024, (hit_kb, clean_kb)
