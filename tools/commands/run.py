"""`swarm run` and `swarm algos`."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from swarm import limits
from swarm.infra import errorlog
from swarm.infra.interrupts import signals_deferred
from swarm.measures import BY_NAME, HEALTH
from swarm.runtime.run import DEFAULT_SCENARIO, RUN_TRANSPORT, TRANSPORTS, ResolvedRun, RunSpec
from tools.commands import options
from transport.networks import NETWORKS


def add_plugin_option(p: argparse.ArgumentParser) -> None:
    """``--plugin MODULE`` (repeatable): load an outside algorithm package's module."""
    p.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                   help="import MODULE (or MODULE:Class) to register its algorithms; agent "
                        "hosts and workers this run starts load it too (repeatable; default: "
                        "only the installed entry points)")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    r = sub.add_parser("run", help="run one scenario with one algorithm",
                       description="Run one scenario with one algorithm; write result.json, "
                                   "trajectory.csv and scenario.json into --out. An "
                                   "interrupted run (Ctrl-C, SIGTERM, a failed host) writes "
                                   "the epochs done, status interrupted (--resume "
                                   "continues it). Exit codes: 0 done, 2 bad input or a "
                                   "failed run, 3 done but agents raised (their errors in "
                                   "agent-errors.log), 130 SIGINT, 143 SIGTERM.")
    r.add_argument("scenario", nargs="?", default=None,
                   help=f"scenario file, generator (random_1..27) or builder (bicycle, taxi, ridehail, "
                        f"napa) name (default {DEFAULT_SCENARIO})")
    r.add_argument("--scenario", "--scenarios", dest="scenario_opt", default=None,
                   metavar="SCENARIO", help="the same as the positional SCENARIO (the spelling "
                                            "compare and experiment use; default random_1)")
    r.add_argument("--algo", default="hoas-paln", help="algorithm name (see `swarm algos`)")
    r.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    r.add_argument("--scenario-seed", type=int, default=None,
                   help="instance of a generated scenario (default: --seed)")
    r.add_argument("--out", type=Path, default=Path("runs/latest"), help="output folder")
    options.mission_time(r)
    options.radius(r)
    r.add_argument("--max-rounds", type=int, default=None,
                   help="negotiation rounds cap (default: the algorithm's, see `swarm algos`)")
    r.add_argument("--tau", type=float, default=None,
                   help="softmax temperature, km (default: the algorithm's)")
    r.add_argument("--param", type=options.name_value, action="append", default=[], metavar="NAME=VALUE",
                   help="any other algorithm parameter (repeatable; ALGO.NAME=VALUE too, as "
                        "compare takes it, for this run's ALGO; default: the algorithm's "
                        "defaults, see `swarm algos`)")
    r.add_argument("--loss", type=float, default=None,
                   help="radio frame loss probability (default: the scenario's radio, 0)")
    r.add_argument("--latency-ms", type=float, default=None,
                   help="radio latency per frame, ms of wall time (default: the scenario's, 0)")
    r.add_argument("--jitter-ms", type=float, default=None,
                   help="extra uniform random latency up to this, ms (default: the scenario's, 0)")
    r.add_argument("--radio", default=None, metavar="PROFILE|FILE.json",
                   help="a radio profile's name (wifi, lora-sf7, ...: swarm channel profiles) "
                        "or a radio document (profile, loss, latency, partitions, failures: "
                        "swarm schema radio; or a profile document); --loss/--latency-ms/"
                        "--jitter-ms override its fields (default: the scenario's radio, "
                        "ideal)")
    r.add_argument("--transport", default=RUN_TRANSPORT, choices=TRANSPORTS,
                   help=f"{RUN_TRANSPORT} (default: real messaging) or memory (lockstep, fast "
                        f"sweeps)")
    r.add_argument("--processes", type=int, default=0,
                   help="zenoh: agent-host processes to spawn (0: agents in this process)")
    r.add_argument("--remote-hosts", type=int, default=0,
                   help="zenoh: also wait for this many `swarm host --connect` hosts")
    r.add_argument("--listen", default=None, metavar="ENDPOINT",
                   help="zenoh: where this run's router listens (default tcp/127.0.0.1:<free>)")
    r.add_argument("--connect", default=None, metavar="ENDPOINT",
                   help="zenoh: join an existing router instead of being one (default: be one)")
    r.add_argument("--run-id", default=None, help="zenoh key space name (default: random)")
    r.add_argument("--phase-timeout-ms", type=float, default=limits.DEFAULT_PHASE_TIMEOUT_S * 1e3,
                   help="zenoh: how long a phase waits for a missing frame")
    r.add_argument("--join-timeout", dest="join_timeout_s", type=float,
                   default=limits.DEFAULT_JOIN_TIMEOUT_S, metavar="S",
                   help="zenoh: give up, naming who is missing, when the agent hosts "
                        "(--processes, --remote-hosts) have not all joined within S seconds "
                        f"(default {limits.DEFAULT_JOIN_TIMEOUT_S:g})")
    r.add_argument("--max-phases", type=int, default=limits.DEFAULT_MAX_PHASES,
                   help="phase cap per epoch")
    r.add_argument("--hop-us", type=float, default=None,
                   help="per-hop transmission cost on the causal decision clock, µs (default: "
                        "zenoh, the one-way floor measured at the start of the run; memory, 0)")
    r.add_argument("--agent-cpu-scale", type=float, default=1.0,
                   help="an agent's CPU time counts this many times on the causal clock (4: "
                        "an onboard computer 4x slower than this core; 0: messaging only)")
    options.decision_timing(r)
    r.add_argument("--standing", choices=("on", "off"), default="on",
                   help="on (default): an agent whose message stands is not called again "
                        "in the epoch and its frame crosses the transport once; off: call "
                        "every agent every phase (the schedule must not change)")
    r.add_argument("--key-file", type=Path, default=None, metavar="FILE",
                   help="zenoh: the run key for `swarm host --key-file` (written there, mode "
                        "0600, if FILE does not exist; needed to --listen beyond loopback; "
                        "default: a fresh key kept in memory)")
    _link_security(r, listener=True)
    r.add_argument("--quiet", action="store_true", help="no per-epoch progress")
    r.add_argument("--resume", action="store_true",
                   help="continue the interrupted run in --out (its result.json, status "
                        "interrupted) with the same options: the epochs done are replayed on "
                        "the world, the rest negotiated; the digest is an uninterrupted run's")
    add_plugin_option(r)
    r.set_defaults(func=_cmd_run)
    h = sub.add_parser("host", help="a standalone agent host joining a zenoh run")
    h.add_argument("--connect", required=True, metavar="ENDPOINT",
                   help="the run's router, e.g. tcp/10.0.0.5:7447")
    h.add_argument("--transport", default=RUN_TRANSPORT, choices=tuple(NETWORKS),
                   help="the run's networked transport")
    h.add_argument("--run-id", required=True, help="the run's key space name (--run-id)")
    h.add_argument("--name", default=None, help="host name (default: r<pid>)")
    h.add_argument("--key-file", type=Path, required=True, metavar="FILE",
                   help="the run key (the file `swarm run --key-file` wrote)")
    h.add_argument("--join-timeout", dest="join_timeout_s", type=float,
                   default=limits.DEFAULT_JOIN_TIMEOUT_S,
                   metavar="S", help="give up, naming the likely cause (a wrong --run-id or "
                                     "--key-file), when no world admits this host within S "
                                     "seconds")
    _link_security(h, listener=False)
    add_plugin_option(h)
    h.set_defaults(func=_cmd_host)
    z = sub.add_parser("router", help="a plain Zenoh router for runs spanning machines")
    z.add_argument("--listen", default="tcp/0.0.0.0:7447", metavar="ENDPOINT",
                   help="where the router listens (default: tcp/0.0.0.0:7447; a tls/ "
                        "endpoint needs --tls-cert and --tls-key)")
    _link_security(z, listener=True)
    z.set_defaults(func=_cmd_router)
    a = sub.add_parser("algos", help="list the registered algorithms and their parameters")
    add_plugin_option(a)
    a.set_defaults(func=_cmd_algos)


def _link_security(p: argparse.ArgumentParser, *, listener: bool) -> None:
    if listener:
        p.add_argument("--tls-cert", default=None, metavar="PEM",
                       help="zenoh: TLS certificate of a tls/ --listen endpoint (default: none, "
                            "no TLS)")
        p.add_argument("--tls-key", default=None, metavar="PEM",
                       help="zenoh: the private key of --tls-cert (default: none)")
    p.add_argument("--tls-ca", default=None, metavar="PEM",
                   help="zenoh: the CA certificate a tls/ endpoint is checked against "
                        "(default: none)")
    p.add_argument("--auth-user", default=None,
                   help="zenoh: user name of Zenoh's user/password link authentication "
                        "(default: none, no password authentication)")
    p.add_argument("--auth-password-file", type=Path, default=None, metavar="FILE",
                   help="zenoh: a file holding the password of --auth-user (default: none)")


def _scenario_of(a: argparse.Namespace) -> str:
    if a.scenario and a.scenario_opt and a.scenario != a.scenario_opt:
        raise ValueError(f"two scenarios given: {a.scenario!r} and --scenario {a.scenario_opt!r}")
    return str(a.scenario or a.scenario_opt or DEFAULT_SCENARIO)


def _cmd_run(a: argparse.Namespace) -> int:

    from scenarios.resolve import resolve_run
    from tools.runs.single import run_folder_held

    limits.check_join_timeout(a.join_timeout_s)
    a.scenario = _scenario_of(a)
    params: dict[str, Any] = {}
    for name, value in a.param:
        algo, dot, own = name.rpartition(".")  # ALGO.NAME, as compare takes it: this run's
        if dot and algo != a.algo:
            raise ValueError(f"--param {name}: {algo} is not this run's algorithm ({a.algo})")
        params[own if dot else name] = value
    if a.max_rounds is not None:
        params["max_rounds"] = a.max_rounds
    if a.tau is not None:
        params["tau"] = a.tau
    radio: dict[str, Any] = {} if a.radio is None else options.radio_settings(a.radio)
    radio |= {k: v for k, v in (("loss", a.loss), ("latency_ms", a.latency_ms),
                                ("jitter_ms", a.jitter_ms)) if v is not None}
    spec = RunSpec(scenario=a.scenario, algorithm=a.algo, seed=a.seed,
                   scenario_seed=a.scenario_seed, interval=a.interval, limit_time=a.limit_time,
                   radius=a.radius, algo_params=params, radio=radio, transport=a.transport,
                   processes=a.processes, remote_hosts=a.remote_hosts, listen=a.listen,
                   connect=a.connect, run_id=a.run_id, phase_timeout_ms=a.phase_timeout_ms,
                   join_timeout_s=a.join_timeout_s,
                   max_phases=a.max_phases, hop_us=a.hop_us, agent_cpu_scale=a.agent_cpu_scale,
                   key_file=a.key_file, tls_cert=a.tls_cert, tls_key=a.tls_key, tls_ca=a.tls_ca,
                   auth_user=a.auth_user, auth_password_file=a.auth_password_file,
                   standing=a.standing == "on", decision_deadline_s=a.decision_deadline_s,
                   decision_time=a.decision_time, time_scale=a.time_scale)
    run = resolve_run(spec)
    with run_folder_held(a.out):  # one run at a time writes a folder
        return _run_into(a, run)


def _run_into(a: argparse.Namespace, run: ResolvedRun) -> int:
    """The run of ``_cmd_run``, into ``a.out`` (held by this process)."""
    from tools.runs.resume import load_interrupted, record_to_json
    from tools.runs.single import answers_all_failed, print_epoch, run_once, write_results

    replay = None
    if a.resume:
        if (a.out / "result.json").is_file():
            replay = load_interrupted(a.out / "result.json", run)
            if replay is None:
                print(f"{a.out / 'result.json'}: the run there is complete; nothing to resume")
                return 0
        else:
            print(f"note: no result.json in {a.out}: nothing to resume, running from the "
                  f"start", file=sys.stderr)
    key = run.setting_key
    resumed = f" (resuming after epoch {len(replay.epochs)})" if replay is not None else ""
    print(f"swarm run {a.scenario} --algo {a.algo} --seed {a.seed} -> {a.out}{resumed}",
          file=sys.stderr)
    log_tmp = a.out.resolve() / ".agent-errors.log.tmp"  # made at the first error only
    log_tmp.unlink(missing_ok=True)
    os.environ[errorlog.ENV] = str(log_tmp)  # spawned hosts append there too
    errorlog.install()

    wrote: list[str] = []  # the status of what this run wrote (not a file there before it)

    def write(doc: dict[str, Any]) -> None:
        with signals_deferred():  # the run's files and its error log as one
            write_results(doc, a.out)
            _keep_log(log_tmp, a.out)
            wrote.append(doc["status"])

    def on_interrupt(doc: dict[str, Any]) -> None:
        if doc["status"] != "complete":
            doc["resume"] = record_to_json(doc["_record"], key)
        write(doc)

    try:
        res = run_once(run, progress=None if a.quiet else print_epoch, replay=replay,
                       on_interrupt=on_interrupt, on_complete=write)
    except KeyboardInterrupt as err:  # (and Terminated): the one line says what was kept
        kept = a.out / "result.json"
        if wrote:  # (a result.json of an earlier run there is not this run's)
            err.args = ((f"the run had finished: its result is in {kept}",)
                        if wrote[-1] == "complete" else
                        (f"kept the epochs done in {kept}; `swarm run ... --out {a.out} "
                         f"--resume` continues",))
        raise
    except BaseException as err:  # a failure once the world had started: where its epochs are
        log_tmp.unlink(missing_ok=True)
        if (isinstance(err, Exception) and wrote and wrote[-1] == "interrupted"
                and len(err.args) == 1):
            err.args = (f"{err.args[0]}; kept the epochs done in {a.out / 'result.json'} "
                        f"(`swarm run ... --out {a.out} --resume` continues)",)
        raise
    finally:
        errorlog.uninstall()
        os.environ.pop(errorlog.ENV, None)
    rpath = a.out / "result.json"
    log = a.out / "agent-errors.log" if (a.out / "agent-errors.log").is_file() else None
    for w in run.scenario_warnings:
        print(f"warning: scenario: {w}", file=sys.stderr)
    d = res["decision"]
    print(f"{res['algorithm']} on {res['scenario']} seed {res['seed']}: "
          f"completion {res['completion_rate']:.1%} ({res['tasks_completed']}/{res['tasks_total']}, "
          f"weighted {res['weighted_completion_rate']:.1%}), "
          f"decision critical path p50 {d['critical_s_p50'] * 1e3:.1f} ms p99 "
          f"{d['critical_s_p99'] * 1e3:.1f} ms (emulator wall p50 "
          f"{d['epoch_wall_s_p50'] * 1e3:.1f} ms p99 {d['epoch_wall_s_p99'] * 1e3:.1f} ms, "
          f"agents' CPU {d['cpu_s_total']:.2f} s), rounds mean {d['rounds_mean']:.1f}, "
          f"moved {res['mean_moving_distance_km']:.2f} km/agent, "
          f"charges {res['charging_events']}, stranded {res['stranded_uavs']}, "
          f"{_deadline_said(res)}{_channel_said(res)}digest {res['schedule_digest'][:12]}")
    if "floor_ratio" in d:
        print(f"decision: epoch p50 {d['epoch_wall_s_p50'] * 1e3:.1f} ms p99 "
              f"{d['epoch_wall_s_p99'] * 1e3:.1f} ms, floor {d['floor_one_way_s'] * 1e6:.0f} µs "
              f"one-way ({d['floor_path']}), floor ratio {d['floor_ratio']:.1f}, "
              f"phase timeouts {res['phase_timeouts']}, wall {res['wall_total_s']:.2f} s")
    llm = d.get("llm")
    failed = answers_all_failed(res)
    if failed:
        print(f"wrote {rpath} and {rpath.parent / 'trajectory.csv'}")
        print(f"error: {failed}", file=sys.stderr)
        _health(res, log)
        return EXIT_AGENT_ERRORS
    if llm and llm.get("invalid"):
        kinds = ", ".join(f"{k} {n}" for k, n in sorted(llm["invalid"].items()))
        print(f"warning: llm: {sum(llm['invalid'].values())} of {llm['requests']} answers "
              f"invalid or missing ({kinds}); those agents took the fallback action "
              f"(is the endpoint up? docs/llm.md)", file=sys.stderr)
    lost = _hosts_lost(res)
    if lost:
        print(f"warning: {lost}", file=sys.stderr)
    print(f"wrote {rpath} and {rpath.parent / 'trajectory.csv'}")
    return _health(res, log)


def _hosts_lost(res: dict[str, Any]) -> str | None:
    """What the run's lost agent hosts were (None: none was lost, or no hosts): the run
    goes on without their agents, so its figures are of a smaller swarm from then on (a
    resumed run starts its hosts anew)."""
    alive = [(i, e["hosts_alive"]) for i, e in enumerate(res["epochs"])
             if e.get("hosts_alive") is not None]
    if not alive:
        return None
    most = max(n for _, n in alive)
    short = [(i, n) for i, n in alive if n < most]
    if not short:
        return None
    return (f"agent hosts were lost during the run: {len(short)} of its {len(res['epochs'])} "
            f"epochs ran with fewer than its {most} host{'s' if most != 1 else ''} (as few "
            f"as {min(n for _, n in short)}, from epoch {short[0][0] + 1}); their agents "
            f"were offline then (hosts_alive and agents_lost_with_host in result.json's "
            f"epochs)")


def _channel_said(res: dict[str, Any]) -> str:
    """The summary line's radio part: the profile and the collision share."""
    ch = res.get("channel") or {}
    return (f"radio {ch.get('profile', 'ideal')} collisions "
            f"{ch.get('collision_share', 0.0):.1%}, ")


def _deadline_said(res: dict[str, Any]) -> str:
    """The summary line's deadline part: the cuts, and the minutes lost to negotiation
    when decisions took time in the world."""
    cuts = res["frames"].get("deadline_cuts", 0)
    d = res["decision"]
    lost = (f"negotiation {d['negotiation_min_per_agent']:.2f} min/agent, "
            if res["params"].get("decision_time") == "world" else "")
    return f"{BY_NAME['deadline_cuts'].summary} {cuts}, {lost}"


#: the exit code of a run that finished but whose agents raised, or whose every model
#: answer failed (docs/results.md)
EXIT_AGENT_ERRORS = 3


def _keep_log(tmp: Path, out: Path) -> Path | None:
    """The run's agent error log, renamed into the run folder (an earlier run's removed)."""
    final = out / "agent-errors.log"
    if tmp.is_file() and tmp.stat().st_size:
        os.replace(tmp, final)
        return final
    final.unlink(missing_ok=True)
    return None


def _health(res: dict[str, Any], log: Path | None) -> int:
    """One line of what went wrong (agent errors, invalid commits, phase timeouts) and the
    first agent error's traceback; exit :data:`EXIT_AGENT_ERRORS` when agents raised."""
    counts = {k: res[k] for k in HEALTH}
    errors = counts["agent_errors"]
    if not any(counts.values()):
        return 0
    records = errorlog.records(log) if log is not None else []
    if errors and records:
        print(f"first agent error:\n{records[0].rstrip()}", file=sys.stderr)
    where = (f"; every error in {log}" if log is not None and len(records) > 1 else "")
    level = "error" if errors else "warning"
    said = ", ".join(f"{n} {BY_NAME[k].summary}" for k, n in counts.items())
    print(f"{level}: {said}{where}", file=sys.stderr)
    return EXIT_AGENT_ERRORS if errors else 0


def _cmd_host(a: argparse.Namespace) -> int:
    import os

    from swarm.runtime.backplane import check_name
    from swarm.runtime.launch import host_process_main
    from swarm.runtime.security import Security, read_key_file, read_secret_file
    from transport.networks import Link

    name = check_name("--name", a.name if a.name is not None else f"r{os.getpid()}")
    check_name("--run-id", a.run_id)
    limits.check_join_timeout(a.join_timeout_s)
    password = (None if a.auth_password_file is None
                else read_secret_file(a.auth_password_file, "--auth-password-file"))
    sec = Security(read_key_file(a.key_file), tls_ca=a.tls_ca, auth_user=a.auth_user,
                   auth_password=password)
    print(f"swarm host {name}: joining run {a.run_id} at {a.connect}", file=sys.stderr)
    link = Link(a.transport, "member", connect=(a.connect,), security=sec.link_security())
    host_process_main(link, a.run_id, name, sec, join_timeout_s=a.join_timeout_s)
    return 0


def _cmd_router(a: argparse.Namespace) -> int:
    import signal
    import threading

    from swarm.runtime.security import read_secret_file
    from transport.networks import LinkSecurity
    from transport.zenoh_transport import run_router

    password = (None if a.auth_password_file is None
                else read_secret_file(a.auth_password_file, "--auth-password-file"))
    link = LinkSecurity(tls_cert=a.tls_cert, tls_key=a.tls_key, tls_ca=a.tls_ca,
                        auth_user=a.auth_user, auth_password=password)
    link.check_listen(a.listen)
    stop = threading.Event()
    secured = ", TLS" if link.tls_cert else ""
    secured += ", user/password" if link.auth_user else ""
    before: dict[int, Any] = {}

    def listening() -> None:  # (the session is open: Ctrl-C or SIGTERM now ends it)
        for sig in (signal.SIGINT, signal.SIGTERM):
            before[sig] = signal.signal(sig, lambda *_: stop.set())
        print(f"swarm router listening on {a.listen}{secured} (Ctrl-C to stop)",
              file=sys.stderr, flush=True)

    try:
        run_router((a.listen,), stop, link, on_open=listening)
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)
    return 0


def _cmd_algos(_a: argparse.Namespace) -> int:
    from swarm.algorithms import describe

    for entry in describe():  # (the built-in ones from their catalogue: nothing imported)
        print(entry.line())
    return 0


