"""Trust and bounds, measured as a hostile or unlucky user meets them: the figures behind
the promises of docs/transport.md (keys, the run id's claim), docs/llm.md (the answer's
bound), docs/viewer.md (pages) and the README (signals), each with its count of tries.

    python -m bench.trust [--tries 10] [--only late,keyless,twins,drip,llm-signal,jobs,page]

The sections (each prints its rows, the machine's load beside them):

* ``late``: ``swarm run random_1`` (in memory, and over Zenoh in this process), SIGTERM
  sent the moment the last epoch's progress line (``epoch  36/36``) is read: in how
  many of the tries ``result.json`` is there and whole, how many are complete (with the
  uninterrupted digest) or interrupted (with the epochs done), and the wall time from
  the signal to the process's exit.
* ``keyless``: a router; a stock Zenoh session without the run's key declares 30 host
  tokens and two world tokens of the run id; then the world (waiting for one remote host)
  and the host start. Does the world start, the host join, and the run end with the same
  digest as in memory?
* ``twins``: two ``swarm run`` of one run id and key through one router started together
  (the gap between the two process starts is printed), each waiting for one remote host,
  then one host: in how many tries exactly one world holds the id (the other says it is
  in use, exit 2) and runs to its end with the host.
* ``drip``: the scripted LLM server (``python -m tests.llm_server --fault drip``) sends
  its headers at once, then the body a byte a second: each ask ends; its answer time
  (``answer_s``, from its request's start) and the caller's wall time beside the
  documented bound (``swarm.algorithms.llm.answer_bound_s``; the first ask of a process
  also makes the client, importing openai, which the bound does not cover).
* ``llm-signal``: a run of the ``llm`` row against that server with ``timeout_s=600``;
  Ctrl-C (SIGINT to the process group) the moment a request is in flight: the wall time
  from the signal to the exit, in memory and over Zenoh with two host processes.
* ``jobs``: ``swarm compare --jobs 10000`` over six cells: the warning, and the largest
  number of grid worker processes alive at once (the process tree sampled every 10 ms).
* ``page``: a run of a scenario named with script-ending, comment and markup sequences,
  its replay page opened in a real headless chromium (``tests/browser.py``): whether
  the page's script ran to its end and drew the 60 agents, with no error and no
  injected element.

Every time here is the emulator machine's wall clock of whole processes (what a user
waits for); the bounds are the documented ones the figures are held against. The machine
is shared: read the wall times with the load beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tests.terminal import SWARM, read_until, start

ROOT = Path(__file__).resolve().parent.parent
SECTIONS = ("late", "keyless", "twins", "drip", "llm-signal", "jobs", "page")
HOSTILE = "<!--<script></script><script>window.pwned=1</script><!-- </SCRIPT ><img src=x>&amp;"


def _load() -> str:
    return "load " + " ".join(f"{x:.1f}" for x in os.getloadavg())


def _start(*args: str, log: Path | None = None) -> subprocess.Popen[bytes]:
    return start(*args, log=log, cwd=ROOT)


def _read_until(p: subprocess.Popen[bytes], marker: bytes, deadline_s: float = 300) -> None:
    read_until(p, marker, deadline_s)


def _key(folder: Path) -> Path:
    k = folder / "run.key"
    k.write_text(os.urandom(32).hex() + "\n")
    k.chmod(0o600)
    return k


def _digest_in_memory(tmp: Path, *args: str) -> str:
    p = subprocess.run([*SWARM, "run", *args, "--quiet", "--transport", "memory", "--out",
                        str(tmp / "mem")], capture_output=True, text=True, cwd=ROOT,
                       timeout=600)
    return p.stdout.split("digest ")[1][:12]


def _ended(procs: list[subprocess.Popen[bytes]], timeout_s: float) -> int:
    """The index of the first of ``procs`` to end."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        for i, p in enumerate(procs):
            try:
                p.wait(0.05)
                return i
            except subprocess.TimeoutExpired:
                continue
    raise RuntimeError("none ended")


def _kill(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait(30)


# ------------------------------------------------------------------ sections
def late(tmp: Path, tries: int) -> None:
    print(f"late SIGTERM right after 'epoch  36/36' of swarm run random_1 ({_load()})")
    want = _digest_in_memory(tmp, "random_1")
    for name, extra in (("memory", ["--transport", "memory"]),
                        ("zenoh", ["--transport", "zenoh"])):
        present = complete = 0
        interrupted: list[int] = []
        codes: dict[int, int] = {}
        took: list[float] = []
        for k in range(tries):
            out = tmp / f"late-{name}-{k}"
            p = _start("run", "random_1", *extra, "--out", str(out))
            _read_until(p, b"epoch  36/36")
            t = time.monotonic()
            os.kill(p.pid, signal.SIGTERM)
            p.communicate(timeout=300)
            took.append(time.monotonic() - t)
            codes[p.returncode] = codes.get(p.returncode, 0) + 1
            res = out / "result.json"
            if res.is_file():
                doc = json.loads(res.read_text())
                present += 1
                if doc["status"] == "complete":
                    complete += doc["schedule_digest"][:12] == want
                else:
                    interrupted.append(doc["epochs_done"])
        print(f"  {name:6s} result.json present {present}/{tries}; complete with the "
              f"uninterrupted digest {complete}, interrupted {len(interrupted)} (epochs done "
              f"{sorted(set(interrupted)) or '-'}); exit codes {codes}; signal to exit "
              f"median {statistics.median(took):.2f} s, max {max(took):.2f} s ({_load()})")


def keyless(tmp: Path, tries: int) -> None:
    import zenoh

    from transport.zenoh_transport import free_tcp_endpoint

    print(f"keyless tokens: 30 host tokens and 2 world tokens of the run id, declared "
          f"before the world starts ({_load()})")
    want = _digest_in_memory(tmp, "random_10", "--seed", "1", "--limit-time", "15")
    ok = 0
    for k in range(max(1, tries // 5)):
        ep = free_tcp_endpoint()
        key = _key(tmp)
        procs = [_start("router", "--listen", ep, log=tmp / f"router{k}.log")]
        try:
            conf = zenoh.Config()
            conf.insert_json5("mode", '"client"')
            conf.insert_json5("connect/endpoints", json.dumps([ep]))
            conf.insert_json5("scouting/multicast/enabled", "false")
            conf.insert_json5("connect/timeout_ms", "60000")
            stranger = zenoh.open(conf)
            lv = stranger.liveliness()
            run = f"dos{k}"
            tokens = [lv.declare_token(f"swarm/{run}/alive/host/r{j}") for j in range(30)]
            tokens += [lv.declare_token(f"swarm/{run}/alive/world"),
                       lv.declare_token(f"swarm/{run}/alive/world/" + "ef" * 16)]
            t0 = time.monotonic()
            out = tmp / f"keyless{k}"
            world = _start("run", "random_10", "--seed", "1", "--limit-time", "15", "--quiet",
                           "--connect", ep, "--run-id", run, "--key-file", str(key),
                           "--remote-hosts", "1", "--out", str(out), log=tmp / f"kw{k}.log")
            host = _start("host", "--connect", ep, "--run-id", run, "--key-file", str(key),
                          "--name", "r1", log=tmp / f"kh{k}.log")
            procs += [world, host]
            wc, hc = world.wait(300), host.wait(60)
            took = time.monotonic() - t0
            for tok in tokens:
                tok.undeclare()
            stranger.close()
        finally:
            _kill(procs)
        doc = json.loads((out / "result.json").read_text()) if wc == 0 else {}
        same = doc.get("schedule_digest", "")[:12] == want
        alive = doc["epochs"][-1]["hosts_alive"] if doc else 0
        ok += wc == 0 and hc == 0 and same and alive == 1
        print(f"  try {k}: world exit {wc}, host exit {hc}, status {doc.get('status')}, "
              f"remote hosts alive at the end {alive}, digest = the memory run's: "
              f"{'yes' if same else 'no'}; world start to end {took:.1f} s ({_load()})")
    print(f"  the real host joined and the real world ran in {ok} of {max(1, tries // 5)}")


def twins(tmp: Path, tries: int) -> None:
    from transport.zenoh_transport import free_tcp_endpoint

    n = max(1, tries // 2)
    print(f"two worlds of one run id started together through one router, {n} tries "
          f"({_load()})")
    ep = free_tcp_endpoint()
    key = _key(tmp)
    procs = [_start("router", "--listen", ep, log=tmp / "twins-router.log")]
    one = 0
    try:
        for k in range(n):
            run = f"twin{k}"
            t0 = time.monotonic()
            worlds = []
            for j in range(2):
                worlds.append(_start("run", "random_10", "--limit-time", "10", "--quiet",
                                     "--connect", ep, "--run-id", run, "--key-file", str(key),
                                     "--remote-hosts", "1", "--out", str(tmp / f"t{k}{j}"),
                                     log=tmp / f"t{k}{j}.log"))
                if j == 0:
                    gap = time.monotonic() - t0
            procs += worlds
            lost = _ended(worlds, 300)
            said = (tmp / f"t{k}{lost}.log").read_text()
            refused = worlds[lost].returncode == 2 and f"run id '{run}' is in use" in said
            host = _start("host", "--connect", ep, "--run-id", run, "--key-file", str(key),
                          log=tmp / f"th{k}.log")
            procs.append(host)
            won = worlds[1 - lost]
            wc, hc = won.wait(300), host.wait(60)
            doc = json.loads((tmp / f"t{k}{1 - lost}" / "result.json").read_text()) \
                if wc == 0 else {}
            good = refused and wc == 0 and hc == 0 and doc.get("status") == "complete"
            one += good
            print(f"  try {k}: starts {gap * 1000:.0f} ms apart; world {lost} refused "
                  f"('in use', exit {worlds[lost].returncode}): {'yes' if refused else 'no'}; "
                  f"world {1 - lost} exit {wc}, status {doc.get('status')}, host exit {hc} "
                  f"({_load()})")
    finally:
        _kill(procs)
    print(f"  exactly one world held the id and ran in {one} of {n}")


def _drip_server(tmp: Path) -> Any:
    from tests.llm_server import Scripted

    return Scripted(tmp, "--fault", "drip", "--drip-s", "1")


def drip(tmp: Path, tries: int) -> None:
    from swarm.agent.registry import make_params
    from swarm.algorithms import get_algorithm
    from swarm.algorithms.llm import answer_bound_s, ask, schema_of

    s = _drip_server(tmp)
    try:
        print(f"an LLM server dripping its body a byte a second ({_load()})")
        for timeout_s, retries in ((3.0, 0), (1.5, 1)):
            p = make_params(get_algorithm("llm"), {"endpoint": s.url, "model": "scripted",
                                                   "timeout_s": timeout_s, "retries": retries,
                                                   "backoff_s": 0.2})
            bound = answer_bound_s(p)  # type: ignore[arg-type]
            took, answer, failures = [], [], set()
            for k in range(max(3, tries // 2) + 1):
                t0 = time.monotonic()
                ans = ask(p, [{"role": "user", "content": f"go {k}"}],  # type: ignore[arg-type]
                          schema_of(["stay", "task:1"]))
                took.append(time.monotonic() - t0)
                answer.append(ans.answer_s)
                failures.add(ans.failure)
            first, took = took[0], took[1:]  # the first makes the client (imports openai)
            print(f"  timeout_s={timeout_s:g} retries={retries}: documented bound "
                  f"{bound:.2f} s; {len(answer)} answers, each a "
                  f"{'/'.join(sorted(str(f) for f in failures))}, answer_s "
                  f"{min(answer):.2f}-{max(answer):.2f} s (worst {max(answer) - bound:+.2f} s "
                  f"against the bound); the caller's wall {min(took):.2f}-{max(took):.2f} s, "
                  f"the first ask {first:.2f} s with the client's making ({_load()})")
    finally:
        s.stop()


def llm_signal(tmp: Path, tries: int) -> None:
    s = _drip_server(tmp)
    try:
        print(f"Ctrl-C while LLM requests drip (timeout_s=600, a request in flight) "
              f"({_load()})")
        for name, extra in (("memory", ["--transport", "memory"]),
                            ("zenoh, 2 host processes", ["--processes", "2"])):
            took: list[float] = []
            codes: dict[int, int] = {}
            for k in range(max(2, tries // 3)):
                seen = len(s.requests())
                p = _start("run", "random_10", "--seed", str(k), "--limit-time", "30",
                           "--algo", "llm", *extra, "--quiet", "--out",
                           str(tmp / f"llm-{len(extra)}-{k}"), "--param", f"endpoint={s.url}",
                           "--param", "model=scripted", "--param", "timeout_s=600",
                           "--param", "retries=0")
                end = time.monotonic() + 300
                while len(s.requests()) <= seen:  # the server's log: a request came in
                    if p.poll() is not None or time.monotonic() > end:
                        raise RuntimeError(f"no request: {p.communicate()[1][-500:]!r}")
                    time.sleep(0.02)
                t = time.monotonic()
                os.killpg(p.pid, signal.SIGINT)
                p.communicate(timeout=300)
                took.append(time.monotonic() - t)
                codes[p.returncode] = codes.get(p.returncode, 0) + 1
            print(f"  {name}: {len(took)} tries, signal to exit {min(took):.2f}-"
                  f"{max(took):.2f} s (the promise: within 5 s), exit codes {codes} "
                  f"({_load()})")
    finally:
        s.stop()


def _descendants(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of every live descendant of ``pid``."""
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        kids.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            try:
                cmd = (Path("/proc") / str(c) / "cmdline").read_bytes().replace(b"\0", b" ")
            except OSError:
                continue
            out.append((c, cmd.decode(errors="replace")))
            todo.append(c)
    return out


def jobs(tmp: Path, tries: int) -> None:
    from tools.runs.compare import usable_cores

    print(f"swarm compare --jobs 10000 over 6 cells ({usable_cores()} usable cores) "
          f"({_load()})")
    p = _start("compare", "--algos", "greedy,kwta", "--scenarios", "random_10", "--seeds",
               "0-2", "--limit-time", "10", "--jobs", "10000", "--quiet", "--bound", "off",
               "--out", str(tmp / "jobs"))
    most, seen = 0, set()
    while p.poll() is None:
        workers = [c for c, cmd in _descendants(p.pid)
                   if "spawn_main" in cmd and "resource_tracker" not in cmd]
        seen.update(workers)
        most = max(most, len(workers))
        time.sleep(0.01)  # (sampling the process tree)
    _, err = p.communicate()
    warning = [ln for ln in err.decode().splitlines() if ln.startswith("warning: --jobs")]
    print(f"  exit {p.returncode}; {warning[0] if warning else 'no warning'}")
    print(f"  grid workers alive at once: at most {most}; started in all {len(seen)} "
          f"({_load()})")


def page(tmp: Path, tries: int) -> None:
    from scenarios.generate import generate
    from scenarios.model import save_scenario
    from tests.browser import Browser

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        print("page: chromium is not installed; skipped")
        return
    names = [HOSTILE, "<!--<script>", "</script><script>window.pwned=1</script>",
             "]]><!--", "x\u2028y\u2029z", '<img src=x onerror="window.pwned=1">']
    print(f"replay pages of hostile scenario names in headless chromium ({_load()})")
    b = Browser(exe, tmp / "profile")
    drew = 0
    try:
        for k, name in enumerate(names):
            scen = generate("random_10", 0).model_copy(update={"name": name})
            path = save_scenario(scen, tmp / f"hostile{k}.json")
            out = tmp / f"hostile{k}"
            for args in (["run", str(path), "--transport", "memory", "--limit-time", "15",
                          "--quiet", "--out", str(out)], ["view", str(out)]):
                r = subprocess.run([*SWARM, *args], capture_output=True, cwd=ROOT, timeout=300)
                assert r.returncode == 0, r.stderr
            pg = b.new_page(f"file://{out / 'replay.html'}#epoch=0")
            state = pg.state()
            title = pg.eval("document.getElementById('title').textContent")
            ok = (state["epoch"] == 0 and len(state["positions"]) == 60 and name in title
                  and pg.eval("window.pwned === undefined")
                  and pg.eval("document.images.length") == 0 and not pg.errors)
            drew += ok
            print(f"  {json.dumps(name)[:70]:72s} drew: {'yes' if ok else 'NO'} "
                  f"(agents drawn {len(state['positions'])}, page errors {len(pg.errors)})")
    finally:
        b.close()
    print(f"  {drew} of {len(names)} pages drew, their names shown as text ({_load()})")


RUNNERS: dict[str, Callable[[Path, int], None]] = {
    "late": late, "keyless": keyless, "twins": twins, "drip": drip, "llm-signal": llm_signal,
    "jobs": jobs, "page": page}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m bench.trust",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--tries", type=int, default=10,
                    help="tries of the late signal (the others scale from it)")
    ap.add_argument("--only", default=",".join(SECTIONS),
                    help=f"comma-separated sections ({', '.join(SECTIONS)})")
    a = ap.parse_args(argv)
    only = [s for s in a.only.split(",") if s]
    bad = [s for s in only if s not in RUNNERS]
    if bad or a.tries < 1:
        ap.error(f"unknown section(s) {bad}" if bad else "--tries must be at least 1")
    with tempfile.TemporaryDirectory(prefix="bench-trust-") as d:
        for s in only:
            folder = Path(d) / s
            folder.mkdir()
            RUNNERS[s](folder, a.tries)
            print(flush=True)


if __name__ == "__main__":
    main()
