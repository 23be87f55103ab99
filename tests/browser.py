"""A real headless browser for the viewer's tests: Debian's chromium, driven over the
Chrome DevTools Protocol (a WebSocket, spoken with aiohttp's client: the library the live
viewer serves with, so nothing else is needed: no webdriver binary, no download).

``Browser`` starts one chromium (a fresh profile in a temporary folder, no network
services of its own) and opens pages; a ``Page`` evaluates JavaScript, waits for a
condition, clicks, presses keys, takes screenshots, and collects console errors and
uncaught exceptions. Pytest never installs chromium: where it is missing the tests skip.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import aiohttp
import pytest

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run",
         "--disable-default-apps", "--disable-extensions", "--mute-audio"]


def chromium_or_skip() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("chromium is not installed (.ci/run installs Debian's chromium; "
                    "locally: apt-get install chromium)")
    return exe


class Page:
    def __init__(self, browser: Browser, ws: aiohttp.ClientWebSocketResponse) -> None:
        self.b, self.ws = browser, ws
        self._id = 0
        self._waiting: dict[int, asyncio.Future[Any]] = {}
        self.errors: list[str] = []
        self._reader = browser.loop.create_task(self._read())

    async def _read(self) -> None:
        async for msg in self.ws:
            if msg.type != aiohttp.WSMsgType.TEXT:
                continue
            m = json.loads(msg.data)
            if "id" in m:
                fut = self._waiting.pop(m["id"], None)
                if fut is not None and not fut.done():
                    fut.set_result(m)
                continue
            method, p = m.get("method"), m.get("params", {})
            if method == "Runtime.exceptionThrown":
                d = p["exceptionDetails"]
                self.errors.append(f"exception: {d.get('exception', {}).get('description') or d['text']}")
            elif method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                self.errors.append("console: " + " ".join(str(a.get("value", a.get("description")))
                                                          for a in p.get("args", [])))
            elif method == "Log.entryAdded" and p["entry"].get("level") == "error":
                self.errors.append(f"log: {p['entry'].get('text')} {p['entry'].get('url', '')}")

    async def _call(self, method: str, **params: Any) -> dict[str, Any]:
        self._id += 1
        fut: asyncio.Future[Any] = self.b.loop.create_future()
        self._waiting[self._id] = fut
        await self.ws.send_str(json.dumps({"id": self._id, "method": method, "params": params}))
        m = await asyncio.wait_for(fut, 60)
        if "error" in m:
            raise RuntimeError(f"{method}: {m['error']}")
        return m.get("result", {})  # type: ignore[no-any-return]

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        return self.b.loop.run_until_complete(self._call(method, **params))

    def eval(self, expr: str) -> Any:
        r = self.call("Runtime.evaluate", expression=expr, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expr}: {r['exceptionDetails'].get('text')}")
        return r["result"].get("value")

    def state(self) -> dict[str, Any]:
        """What the page says it draws (its ``<output id="state">``)."""
        text = self.eval("document.getElementById('state').textContent")
        return json.loads(text) if text else {}

    def wait_for(self, expr: str, timeout: float = 30.0) -> Any:
        """Poll ``expr`` until it is truthy (a condition, not a fixed sleep)."""
        end = time.monotonic() + timeout
        while True:
            with contextlib.suppress(RuntimeError):  # the page may be navigating
                v = self.eval(expr)
                if v:
                    return v
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout} s waiting for {expr}")
            self.b.loop.run_until_complete(asyncio.sleep(0.05))

    def goto(self, url: str) -> None:
        self.call("Page.navigate", url=url)
        self.wait_for("document.readyState === 'complete' && "
                      "document.getElementById('state') !== null")

    def click(self, selector: str) -> None:
        self.eval(f"document.querySelector({json.dumps(selector)}).click()")

    def key(self, key: str) -> None:
        code = {"ArrowRight": 39, "ArrowLeft": 37, " ": 32}[key]
        for kind in ("keyDown", "keyUp"):
            self.call("Input.dispatchKeyEvent", type=kind, key=key, windowsVirtualKeyCode=code,
                      code=key if key != " " else "Space")

    def screenshot(self, path: Path) -> Path:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(base64.b64decode(data))
        return path


class Browser:
    """One headless chromium on a free DevTools port, with a fresh profile."""

    def __init__(self, exe: str, profile: Path, size: tuple[int, int] = (1280, 820)) -> None:
        self.loop = asyncio.new_event_loop()
        self.proc = subprocess.Popen(
            [exe, *FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0",
             "--remote-debugging-address=127.0.0.1", f"--window-size={size[0]},{size[1]}",
             "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
        found: list[str] = []
        ready = threading.Event()

        def watch() -> None:  # chromium says where its DevTools listen on stderr
            assert self.proc.stderr is not None
            for line in self.proc.stderr:
                m = re.search(r"DevTools listening on (ws://\S+)", line)
                if m and not found:
                    found.append(m.group(1))
                    ready.set()
            ready.set()

        threading.Thread(target=watch, daemon=True).start()
        if not ready.wait(60) or not found:
            self.close()
            raise RuntimeError("chromium did not start its DevTools endpoint")
        self.http = "http://" + found[0].split("/")[2]
        self.session = self.loop.run_until_complete(self._session())
        self.pages: list[Page] = []

    async def _session(self) -> aiohttp.ClientSession:
        return aiohttp.ClientSession()

    def new_page(self, url: str = "about:blank") -> Page:
        async def open_() -> Page:
            async with self.session.put(f"{self.http}/json/new?about:blank") as r:
                target = await r.json(content_type=None)
            ws = await self.session.ws_connect(target["webSocketDebuggerUrl"], max_msg_size=0)
            page = Page(self, ws)
            for domain in ("Runtime", "Log", "Page"):
                await page._call(f"{domain}.enable")
            return page

        page = self.loop.run_until_complete(open_())
        self.pages.append(page)
        if url != "about:blank":
            page.goto(url)
        return page

    def close(self) -> None:
        async def shut() -> None:
            for p in getattr(self, "pages", []):
                await p.ws.close()
                p._reader.cancel()
            if hasattr(self, "session"):
                await self.session.close()

        with contextlib.suppress(Exception):
            self.loop.run_until_complete(shut())
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)
        self.loop.close()
