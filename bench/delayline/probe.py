"""Probes that measure a delay line from inside its namespaces (run with ``ip netns exec``).

    python -m bench.delayline.probe udp-recv --bind IP:PORT --count N [--timeout S]
    python -m bench.delayline.probe udp-send --to IP:PORT --count N --rate PPS [--size B]
    python -m bench.delayline.probe ping --to IP --count N --rate PPS

The one-way delay of a UDP datagram is the receiver's kernel receive timestamp
(``SO_TIMESTAMPNS``) minus the sender's clock just before ``sendto``, both
``CLOCK_REALTIME`` of the same machine (namespaces share it). The ping is a real ICMP
echo (a raw socket, answered by the other namespace's kernel); its round trip is the
kernel timestamp of the reply minus the clock at the send. Each prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import socket
import struct
import sys
import time

SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_HDR = struct.Struct("!Iq")  # sequence number, send time (ns, CLOCK_REALTIME)


def _addr(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


def _kernel_ns(ancdata: list[tuple[int, int, bytes]]) -> int | None:
    for level, kind, data in ancdata:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= 16:
            sec, nsec = struct.unpack("qq", data[:16])
            return int(sec) * 1_000_000_000 + int(nsec)
    return None


def _pace(t0: float, i: int, rate: float) -> None:
    wait = t0 + i / rate - time.perf_counter()
    if wait > 0:
        time.sleep(wait)


def udp_recv(bind: str, count: int, timeout_s: float) -> dict[str, object]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    s.bind(_addr(bind))
    print("listening", flush=True)
    delays: list[float] = []
    seqs: set[int] = set()
    reordered = 0
    last = -1
    deadline = time.monotonic() + timeout_s
    while len(delays) < count:
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([s], [], [], left)[0]:
            break
        data, anc, _flags, _src = s.recvmsg(65536, socket.CMSG_SPACE(16))
        t_rx = _kernel_ns(anc) or time.time_ns()
        if len(data) < _HDR.size:
            continue
        seq, t_tx = _HDR.unpack_from(data)
        if seq in seqs:
            continue
        seqs.add(seq)
        reordered += seq < last
        last = max(last, seq)
        delays.append((t_rx - t_tx) / 1e3)
    return {"one_way_us": delays, "received": len(delays), "reordered": reordered}


def udp_send(to: str, count: int, rate: float, size: int) -> dict[str, object]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dest = _addr(to)
    pad = b"\0" * max(0, size - _HDR.size)
    t0 = time.perf_counter()
    for i in range(count):
        _pace(t0, i, rate)
        s.sendto(_HDR.pack(i, time.time_ns()) + pad, dest)
    took = time.perf_counter() - t0
    return {"sent": count, "rate": count / took if took > 0 else 0.0}


def _checksum(b: bytes) -> int:
    if len(b) % 2:
        b += b"\0"
    total = sum(struct.unpack(f"!{len(b) // 2}H", b))
    total = (total >> 16) + (total & 0xFFFF)
    total += total >> 16
    return ~total & 0xFFFF


def ping(to: str, count: int, rate: float) -> dict[str, object]:
    s = socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_ICMP)
    s.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    ident = os.getpid() & 0xFFFF
    sent: dict[int, int] = {}
    rtts: list[float] = []

    def drain(wait_s: float) -> None:
        while select.select([s], [], [], max(0.0, wait_s))[0]:
            wait_s = 0.0
            data, anc, _f, _a = s.recvmsg(2048, socket.CMSG_SPACE(16))
            t_rx = _kernel_ns(anc) or time.time_ns()
            ihl = (data[0] & 0x0F) * 4
            if len(data) < ihl + 8:
                continue
            kind, _code, _ck, rid, seq = struct.unpack_from("!BBHHH", data, ihl)
            if kind == 0 and rid == ident and seq in sent:
                rtts.append((t_rx - sent.pop(seq)) / 1e3)

    t0 = time.perf_counter()
    for i in range(count):
        wait = t0 + i / rate - time.perf_counter()
        drain(wait)
        body = struct.pack("!BBHHH", 8, 0, 0, ident, i & 0xFFFF) + b"swarm-delayline!" * 3
        pkt = body[:2] + struct.pack("!H", _checksum(body)) + body[4:]
        sent[i & 0xFFFF] = time.time_ns()
        s.sendto(pkt, (to, 0))
    deadline = time.perf_counter() + 2.0
    while sent and time.perf_counter() < deadline:
        drain(deadline - time.perf_counter())
    return {"rtt_us": rtts, "sent": count, "lost": len(sent)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("udp-recv")
    r.add_argument("--bind", required=True)
    r.add_argument("--count", type=int, required=True)
    r.add_argument("--timeout", type=float, default=60.0)
    u = sub.add_parser("udp-send")
    u.add_argument("--to", required=True)
    u.add_argument("--count", type=int, required=True)
    u.add_argument("--rate", type=float, required=True)
    u.add_argument("--size", type=int, default=64)
    p = sub.add_parser("ping")
    p.add_argument("--to", required=True)
    p.add_argument("--count", type=int, required=True)
    p.add_argument("--rate", type=float, default=100.0)
    a = ap.parse_args(argv)
    if a.cmd == "udp-recv":
        out = udp_recv(a.bind, a.count, a.timeout)
    elif a.cmd == "udp-send":
        out = udp_send(a.to, a.count, a.rate, a.size)
    else:
        out = ping(a.to, a.count, a.rate)
    sys.stdout.write(json.dumps(out) + "\n")


if __name__ == "__main__":
    main()
