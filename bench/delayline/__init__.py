"""A real delayed network on one machine: network namespaces joined by a delaying switch.

The switch is ``delayline.c`` (next to this file), built with the system ``cc`` into a
private temporary folder each time a :class:`DelayNet` starts; the binary is never kept.
It runs in the caller's namespace, opens one TAP device inside each node's namespace and
forwards Ethernet frames between them like a learning switch, every copy after its own
one-way delay (``D``, optional uniform or normal jitter, optional Bernoulli loss, every
draw keyed by the seed), at real-time priority (``docs/latency.md``, *Against a real
delayed network*).

    with DelayNet(["w", "h1", "h2"], delay_ms=20) as net:
        p = net.popen("h1", [sys.executable, "-m", "tools.commands.cli", "host", ...])
        net.ip("w")                                      # the node's address

What it sets up, so that the line delays only what it should: IPv6 off in every
namespace before its TAP exists (no neighbour discovery chatter), fixed MAC addresses and
permanent neighbour entries (no ARP through the line, no entry going stale), and TCP
that starts with a wide window (route ``initcwnd``/``initrwnd`` 100) and does not fall back
to slow start after idle (a quiet Zenoh link would otherwise restart from a small
window). Everything it made (namespaces, TAPs, the switch, every process started in a
namespace) is removed on exit, on an exception, on Ctrl-C and, through
:func:`exit_on_signals`, on SIGTERM and SIGHUP; namespaces that a killed earlier run left
behind (their creator's process id no longer alive) are removed at the next start.
"""

from __future__ import annotations

import ctypes
import json
import os
import re
import select
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any

SOURCE = Path(__file__).with_name("delayline.c")
PREFIX = "swdl"  # namespaces are named swdl<creator pid>-<node>
IFNAME = "dl0"  # the TAP's name inside every node's namespace
SUBNET = "10.231.0"  # nodes are .1, .2, ...: private to the namespaces, nothing else sees it
_STALE = re.compile(rf"^{PREFIX}(\d+)-")


class DelayLineError(RuntimeError):
    """The delay line could not be built or set up (the message says which step)."""


def unavailable() -> str | None:
    """Why a delay line cannot run here (``None``: it can)."""
    if os.geteuid() != 0:
        return "needs root (network namespaces, TAP devices, real-time priority)"
    if not os.path.exists("/dev/net/tun"):
        return "needs /dev/net/tun (TAP devices)"
    for tool in ("ip", "cc"):
        if shutil.which(tool) is None:
            return f"needs `{tool}` ({'iproute2' if tool == 'ip' else 'a C compiler'})"
    try:
        os.close(os.open("/dev/net/tun", os.O_RDWR))
    except OSError as err:
        return f"/dev/net/tun cannot be opened here: {err.strerror}"
    probe = f"{PREFIX}{os.getpid()}-probe"
    r = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        return f"`ip netns add` does not work here: {r.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True, timeout=30)
    return None


def build(folder: Path) -> Path:
    """Compile the switch into ``folder``; returns the binary's path."""
    out = folder / "delayline"
    r = subprocess.run(["cc", "-O2", "-Wall", "-std=gnu11", "-o", str(out), str(SOURCE), "-lm"],
                       capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        first = (r.stderr.strip().splitlines() or ["(no output)"])[0]
        raise DelayLineError(f"cc could not build {SOURCE.name}: {first}")
    return out


def _run(*cmd: str) -> str:
    r = subprocess.run(list(cmd), capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        raise DelayLineError(f"`{' '.join(cmd)}` failed: {r.stderr.strip() or r.returncode}")
    return r.stdout


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _netns_list() -> list[str]:
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, timeout=30).stdout
    return [line.split()[0] for line in out.splitlines() if line.strip()]


def _kill_inside(ns: str) -> None:
    """SIGKILL every process still running in namespace ``ns`` (only ever one of ours)."""
    r = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True, timeout=30)
    for tok in r.stdout.split():
        with suppress(ProcessLookupError, ValueError):
            os.kill(int(tok), signal.SIGKILL)


def remove_stale() -> list[str]:
    """Delete the namespaces of delay lines whose creator is dead; returns their names."""
    gone = []
    for ns in _netns_list():
        m = _STALE.match(ns)
        if m and not _alive(int(m.group(1))):
            _kill_inside(ns)
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)
            gone.append(ns)
    return gone


def _terminate(procs: Sequence[subprocess.Popen[Any]], grace_s: float = 10.0) -> None:
    for p in procs:
        if p.poll() is None:
            with suppress(ProcessLookupError):
                p.terminate()
    deadline = time.monotonic() + grace_s
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


class DelayNet:
    """Namespaces ``nodes`` (short names), each with one TAP on the delaying switch.

    ``delay_ms`` is the one-way delay of every crossing (node to node: one crossing);
    ``jitter_ms`` the half-width of a uniform jitter (``U[D - J, D + J]``) or the standard
    deviation of a normal one (``max(0, D + J z)``); ``loss`` the probability that a frame
    copy is dropped; ``seed`` keys every draw; ``keep_order`` keeps a jittered link from
    reordering frames.
    """

    def __init__(self, nodes: Sequence[str], delay_ms: float, *, jitter_ms: float = 0.0,
                 jitter: str = "uniform", loss: float = 0.0, seed: int = 0,
                 keep_order: bool = False, queue: int = 8192) -> None:
        if len(set(nodes)) != len(nodes) or len(nodes) < 2:
            raise DelayLineError(f"a delay line needs at least two distinct nodes, not {nodes}")
        for n in nodes:
            if not re.fullmatch(r"[a-z0-9]{1,8}", n):
                raise DelayLineError(f"node name {n!r}: 1-8 lower-case letters or digits")
        if len(nodes) > 16:
            raise DelayLineError(f"at most 16 nodes, not {len(nodes)}")
        if delay_ms < 0 or jitter_ms < 0 or not 0 <= loss <= 1:
            raise DelayLineError(f"delay {delay_ms} ms, jitter {jitter_ms} ms, loss {loss}: "
                                 "the delays must be >= 0 and the loss in [0, 1]")
        if jitter not in ("uniform", "normal"):
            raise DelayLineError(f"jitter must be uniform or normal, not {jitter!r}")
        self.nodes = list(nodes)
        self.delay_ms, self.jitter_ms, self.jitter, self.loss = delay_ms, jitter_ms, jitter, loss
        self.seed, self.keep_order, self.queue = seed, keep_order, queue
        self.tag = f"{PREFIX}{os.getpid()}"
        self._made: list[str] = []
        self._procs: list[subprocess.Popen[Any]] = []
        self._switch: subprocess.Popen[str] | None = None
        self._lines: list[str] = []
        self._line_ev = threading.Condition()
        self._stderr: list[str] = []
        self._tmp: Path | None = None
        self.final_stats: dict[str, Any] | None = None

    # ---------------------------------------------------------------- naming
    def ns(self, node: str) -> str:
        """The namespace of ``node``."""
        return f"{self.tag}-{node}"

    def ip(self, node: str) -> str:
        """The IPv4 address of ``node`` on the line."""
        return f"{SUBNET}.{self.nodes.index(node) + 1}"

    def mac(self, node: str) -> str:
        return f"02:5d:1e:00:00:{self.nodes.index(node) + 1:02x}"

    # ---------------------------------------------------------------- life
    def __enter__(self) -> DelayNet:
        try:
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def start(self) -> None:
        why = unavailable()
        if why is not None:
            raise DelayLineError(why)
        remove_stale()
        self._tmp = Path(tempfile.mkdtemp(prefix="swarm-delayline-"))
        binary = build(self._tmp)
        for node in self.nodes:
            ns = self.ns(node)
            _run("ip", "netns", "add", ns)
            self._made.append(ns)
            _run("ip", "-n", ns, "link", "set", "lo", "up")
            # before the TAP exists: no IPv6 on it, so no neighbour discovery through the line
            sysctls = ["net.ipv4.tcp_slow_start_after_idle=0"]
            if os.path.exists("/proc/sys/net/ipv6"):
                sysctls += ["net.ipv6.conf.all.disable_ipv6=1",
                            "net.ipv6.conf.default.disable_ipv6=1"]
            _run("ip", "netns", "exec", ns, "sysctl", "-q", "-w", *sysctls)
        cmd = [str(binary), "--delay-us", f"{self.delay_ms * 1e3:.3f}",
               "--jitter-us", f"{self.jitter_ms * 1e3:.3f}", "--jitter", self.jitter,
               "--loss", repr(self.loss), "--seed", str(self.seed), "--queue", str(self.queue),
               *(["--keep-order"] if self.keep_order else []),
               *(f"{self.ns(n)}:{IFNAME}" for n in self.nodes)]
        self._switch = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True, start_new_session=True)
        self._wait_ready()
        threading.Thread(target=self._read_stdout, daemon=True).start()
        threading.Thread(target=self._read_stderr, daemon=True).start()
        for node in self.nodes:
            ns = self.ns(node)
            _run("ip", "-n", ns, "link", "set", IFNAME, "address", self.mac(node))
            _run("ip", "-n", ns, "addr", "add", f"{self.ip(node)}/24", "dev", IFNAME)
            _run("ip", "-n", ns, "link", "set", IFNAME, "up")
            # a fresh TCP connection starts with a wide window, as one warmed up would
            _run("ip", "-n", ns, "route", "replace", f"{SUBNET}.0/24", "dev", IFNAME, "proto",
                 "kernel", "scope", "link", "src", self.ip(node), "initcwnd", "100",
                 "initrwnd", "100")
            for other in self.nodes:
                if other != node:
                    _run("ip", "-n", ns, "neigh", "replace", self.ip(other), "lladdr",
                         self.mac(other), "dev", IFNAME, "nud", "permanent")

    def _wait_ready(self) -> None:
        sw = self._switch
        assert sw is not None and sw.stdout is not None and sw.stderr is not None
        ready, _, _ = select.select([sw.stdout], [], [], 30)
        line = sw.stdout.readline() if ready else ""
        if line.strip() == "ready":
            return
        if sw.poll() is None:
            sw.kill()
        sw.wait(timeout=10)
        err = sw.stderr.read().strip()
        raise DelayLineError(f"the switch did not start: {err or 'no answer in 30 s'}")

    def _read_stdout(self) -> None:
        sw = self._switch
        assert sw is not None and sw.stdout is not None
        for line in sw.stdout:
            with self._line_ev:
                self._lines.append(line)
                self._line_ev.notify_all()

    def _read_stderr(self) -> None:
        sw = self._switch
        assert sw is not None and sw.stderr is not None
        for line in sw.stderr:
            self._stderr.append(line.rstrip())

    @property
    def warnings(self) -> list[str]:
        """What the switch said on stderr (no real-time priority, a port gone, ...)."""
        return list(self._stderr)

    def stats(self, timeout_s: float = 10.0) -> dict[str, Any]:
        """The switch's counters and lateness since the last call (then reset)."""
        sw = self._switch
        if sw is None or sw.poll() is not None:
            raise DelayLineError("the switch is not running")
        with self._line_ev:
            n = len(self._lines)
            sw.send_signal(signal.SIGUSR1)
            if not self._line_ev.wait_for(lambda: len(self._lines) > n, timeout_s):
                raise DelayLineError("the switch did not report its counters")
            doc: dict[str, Any] = json.loads(self._lines[n])
        return doc

    def popen(self, node: str, cmd: Sequence[str], **kw: Any) -> subprocess.Popen[Any]:
        """Start ``cmd`` inside ``node``'s namespace; it is stopped at :meth:`close`."""
        p: subprocess.Popen[Any] = subprocess.Popen(["ip", "netns", "exec", self.ns(node), *cmd],
                                                    preexec_fn=_die_with_parent, **kw)
        self._procs.append(p)
        return p

    def close(self) -> None:
        """Stop every process started here, the switch, and delete the namespaces.
        Idempotent; a Ctrl-C during the clean-up does not cut it short."""
        old = None
        with suppress(ValueError):  # not the main thread: signals stay as they are
            old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            _terminate(self._procs)
            self._procs = []
            for ns in self._made:
                _kill_inside(ns)
            sw, self._switch = self._switch, None
            if sw is not None:
                _terminate([sw])
                with suppress(ValueError, json.JSONDecodeError):
                    tail = [ln for ln in self._lines if ln.startswith("{")]
                    if tail:
                        self.final_stats = json.loads(tail[-1])
            for ns in reversed(self._made):
                subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)
            self._made = []
            if self._tmp is not None:
                shutil.rmtree(self._tmp, ignore_errors=True)
                self._tmp = None
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)

    def leftovers(self) -> list[str]:
        """What of this delay line still exists (namespaces, the switch): empty after close."""
        left = [ns for ns in _netns_list() if ns.startswith(self.tag + "-")]
        if self._switch is not None and self._switch.poll() is None:
            left.append(f"switch pid {self._switch.pid}")
        return left


def _die_with_parent() -> None:
    """In a child before it runs its program: SIGTERM it when this process dies, even by
    SIGKILL (``ip netns exec`` execs the program, which keeps the setting)."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG


def _raise_exit(signum: int, _frame: FrameType | None) -> None:
    raise SystemExit(128 + signum)


@contextmanager
def exit_on_signals() -> Iterator[None]:
    """SIGTERM and SIGHUP end the program like an exception, so that every ``with
    DelayNet(...)`` unwinds and removes what it made (Ctrl-C does so already)."""
    old = {s: signal.signal(s, _raise_exit) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
