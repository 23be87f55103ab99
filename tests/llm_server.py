"""A scripted OpenAI-compatible chat-completions server, for the tests and figures of the
``llm`` row (docs/llm.md). It is a real HTTP server (the standard library's), not a model:
it reads the request's ``response_format`` json_schema and answers with a seeded choice
among the schema's ``enum`` of action ids, a pure function of (seed, messages, enum), so
the same prompt always gets the same answer whatever the order of requests.

    python -m tests.llm_server --port 8000 --seed 0 [--delay-ms 20] [--fault KIND]

It prints ``READY <API base>`` on its first line once it listens. Fault modes make it
misbehave on a share of the requests (``--fault-rate``, drawn per request from the same
hash): ``bad_json`` (content that is not JSON), ``out_of_set`` (an action outside the
enum), ``http_500``, ``slow`` (answers after ``--slow-s``), ``drop`` (closes the
connection without an answer), ``bad_body`` (HTTP 200 with a body that is not JSON),
``drip`` (sends the headers at once, then the body one byte every ``--drip-s``: no read
ever waits long, the whole answer takes minutes).
With ``--key-env NAME`` it refuses (401) any request whose bearer token is not the value
of that variable. ``--log FILE`` appends one JSON line per
request: the enum, the answer (or fault), the user message, and when it came in and
when the answer went out (``t_in``, ``t_out``: the server's monotonic clock, seconds).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import socket
import subprocess
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

FAULTS = ("none", "bad_json", "out_of_set", "http_500", "slow", "drop", "bad_body", "drip")
MAX_BODY = 1 << 20
POLICY = "seeded uniform choice among the schema's enum (sha256 of seed, messages, enum)"


def choose(seed: int, messages: list[Any], enum: list[str]) -> tuple[str, float]:
    """The scripted policy: (answer, a uniform draw in [0, 1) for the fault decision)."""
    h = hashlib.sha256(json.dumps([seed, messages, enum], sort_keys=True).encode()).digest()
    return enum[int.from_bytes(h[:8], "big") % len(enum)], int.from_bytes(h[8:16], "big") / 2**64


class Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, addr: tuple[str, int], args: argparse.Namespace) -> None:
        super().__init__(addr, Handler)
        self.args = args
        self.lock = threading.Lock()
        self.key = os.environ.get(args.key_env, "") if args.key_env else None

    def handle_error(self, request: Any, client_address: Any) -> None:
        pass  # a client that timed out and left (the slow mode): nothing to report

    def log(self, rec: dict[str, Any]) -> None:
        if self.args.log:
            with self.lock, open(self.args.log, "a", encoding="utf-8") as f:
                f.write(json.dumps(rec, sort_keys=True) + "\n")


class Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    disable_nagle_algorithm = True  # headers and body in two writes: no 40 ms delayed ACK
    server: Server

    def log_message(self, format: str, *args: Any) -> None:
        pass

    def _json(self, code: int, obj: Any) -> None:
        data = json.dumps(obj).encode()
        self.send_response(code)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def _error(self, code: int, msg: str) -> None:
        self._json(code, {"error": {"message": msg, "type": "invalid_request_error"}})

    def do_GET(self) -> None:
        if self.path.rstrip("/") == "/v1/models":
            self._json(200, {"object": "list", "data": [
                {"id": self.server.args.model, "object": "model", "owned_by": "scripted"}]})
        else:
            self._error(404, f"no route {self.path}")

    def do_POST(self) -> None:
        args = self.server.args
        n = int(self.headers.get("Content-Length") or 0)
        if self.path.rstrip("/") != "/v1/chat/completions":
            self.rfile.read(min(n, MAX_BODY))
            return self._error(404, f"no route {self.path}")
        if not 0 < n <= MAX_BODY:
            self.close_connection = True
            return self._error(413, "body missing or too large")
        raw = self.rfile.read(n)
        if self.server.key is not None and (
                self.headers.get("Authorization") != f"Bearer {self.server.key}"):
            return self._error(401, "bad API key")
        try:
            req = json.loads(raw)
            messages = req["messages"]
            rf = req["response_format"]
            assert rf["type"] == "json_schema"
            enum = rf["json_schema"]["schema"]["properties"]["action"]["enum"]
            assert isinstance(enum, list) and enum and all(isinstance(e, str) for e in enum)
        except (ValueError, KeyError, TypeError, AssertionError):
            return self._error(400, "need messages and a json_schema response_format whose "
                                    "schema has properties.action.enum")
        t_in = time.monotonic()
        answer, draw = choose(args.seed, messages, enum)
        fault = args.fault if args.fault != "none" and draw < args.fault_rate else "none"
        user = next((m.get("content", "") for m in reversed(messages)
                     if isinstance(m, dict) and m.get("role") == "user"), "")
        if args.delay_ms:
            time.sleep(args.delay_ms / 1000)
        self.server.log({"enum": enum, "answer": answer, "fault": fault, "user": user,
                         "model": req.get("model"), "t_in": t_in, "t_out": time.monotonic()})
        if fault == "drop":
            self.close_connection = True
            self.connection.shutdown(socket.SHUT_RDWR)
            return None
        if fault == "bad_body":
            data = b"<html>not a chat completion</html>"
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)
            return None
        if fault == "drip":
            data = json.dumps({"choices": [{"index": 0, "message": {
                "role": "assistant", "content": json.dumps({"action": answer})}}]}).encode()
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.flush()
            try:
                for k in range(len(data)):
                    self.wfile.write(data[k:k + 1])
                    self.wfile.flush()
                    time.sleep(args.drip_s)
            except OSError:  # the client gave up: as it should
                self.close_connection = True
            return None
        if fault == "http_500":
            return self._json(500, {"error": {"message": "scripted failure", "type": "server"}})
        if fault == "slow":
            time.sleep(args.slow_s)
        content = {"bad_json": "I would go to " + answer,
                   "out_of_set": json.dumps({"action": "task:999999999"})}.get(
            fault, json.dumps({"action": answer}))
        prompt_tokens = sum(len(str(m.get("content", "")).split()) for m in messages
                            if isinstance(m, dict))
        done = len(content.split())
        self._json(200, {
            "id": "chatcmpl-scripted", "object": "chat.completion", "created": 0,
            "model": req.get("model") or args.model,
            "choices": [{"index": 0, "finish_reason": "stop",
                         "message": {"role": "assistant", "content": content}}],
            "usage": {"prompt_tokens": prompt_tokens, "completion_tokens": done,
                      "total_tokens": prompt_tokens + done}})
        return None


class Scripted:
    """This server in a child process, for a test: ``url`` is its API base once it listens,
    ``requests()`` what it was asked (its log, in ``folder``), ``stop()`` ends it."""

    def __init__(self, folder: Path, *args: str, env: dict[str, str] | None = None) -> None:
        self.log = folder / f"llm-server-{os.getpid()}-{id(self)}.jsonl"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tests.llm_server", "--port", "0", "--log", str(self.log),
             "--exit-on-eof", *args], cwd=Path(__file__).resolve().parent.parent,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env={**os.environ, **(env or {})})
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()  # blocks until it listens (or dies)
        assert line.startswith("READY "), f"server did not start: {line!r} {self.stderr()}"
        self.url = line.split()[1]

    def stderr(self) -> str:
        if self.proc.poll() is None:
            return ""
        assert self.proc.stderr is not None
        return self.proc.stderr.read()

    def requests(self) -> list[dict[str, Any]]:
        if not self.log.exists():
            return []
        return [json.loads(x) for x in self.log.read_text().splitlines()]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=30)
        for f in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            if f is not None:
                f.close()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m tests.llm_server", description=__doc__.split(
        "\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=8000, help="0: any free port")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--model", default="scripted")
    ap.add_argument("--delay-ms", type=float, default=0.0, help="added to every answer")
    ap.add_argument("--fault", choices=FAULTS, default="none")
    ap.add_argument("--fault-rate", type=float, default=1.0, help="share of faulty answers")
    ap.add_argument("--slow-s", type=float, default=5.0, help="the slow mode's answer time")
    ap.add_argument("--drip-s", type=float, default=1.0, help="the drip mode's byte interval")
    ap.add_argument("--key-env", default=None, help="require this variable's value as the key")
    ap.add_argument("--log", default=None, help="append one JSON line per request")
    ap.add_argument("--exit-on-eof", action="store_true",
                    help="stop when stdin closes (a test's server dies with the test)")
    args = ap.parse_args(argv)
    if not 0 <= args.fault_rate <= 1 or args.delay_ms < 0 or args.slow_s < 0:
        ap.error("--fault-rate must be in [0, 1], --delay-ms and --slow-s >= 0")
    try:
        srv = Server((args.host, args.port), args)
    except OSError as err:
        sys.exit(f"llm_server: cannot listen on {args.host}:{args.port}: {err}")
    print(f"READY http://{args.host}:{srv.server_address[1]}/v1", flush=True)
    if args.exit_on_eof:
        def watch() -> None:
            sys.stdin.read()  # returns when the parent closes the pipe or dies
            srv.shutdown()

        threading.Thread(target=watch, daemon=True).start()
    try:
        srv.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        pass
    finally:
        srv.server_close()


if __name__ == "__main__":
    main()
