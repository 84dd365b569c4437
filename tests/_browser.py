"""Headless Chromium driven over the DevTools protocol on a pipe, for the browser tests.

Chromium's ``--remote-debugging-pipe`` reads protocol commands on file descriptor 3
and writes replies and events on 4, each message JSON ended by a NUL byte: no
websocket, no driver binary and no Python package beyond the standard library (the
Debian package ``chromium`` is all it needs).  Only what the tests use is here:
navigate, evaluate, mouse events, screenshots.
"""
from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "chrome")


def find_chromium() -> str | None:
    """The browser to drive: ``$DDE_CHROMIUM``, else the first of ``chromium``,
    ``chromium-browser``, ... on the PATH (``/usr/bin/chromium`` from Debian's package)."""
    env = os.environ.get("DDE_CHROMIUM")
    if env:
        return env if Path(env).is_file() else None
    for name in CANDIDATES:
        p = shutil.which(name)
        if p:
            return p
    return None


class BrowserError(RuntimeError):
    pass


class Chromium:
    """One headless browser with one page; use as a context manager."""

    def __init__(self, exe: str, width: int = 1400, height: int = 800, timeout_s: float = 60.0):
        self.timeout = timeout_s
        self.profile = tempfile.mkdtemp(prefix="dde-chromium-")
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()

        def fds():  # in the child: our pipe ends as fds 3 and 4
            a, b = os.dup(to_child_r), os.dup(from_child_w)
            os.dup2(a, 3)
            os.dup2(b, 4)

        args = [exe, "--headless", "--remote-debugging-pipe", "--no-first-run", "--no-default-browser-check",
                "--disable-extensions", "--disable-background-networking", "--disable-sync",
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader", f"--window-size={width},{height}",
                f"--user-data-dir={self.profile}", "about:blank"]
        if os.geteuid() == 0:
            args.insert(1, "--no-sandbox")  # Chromium refuses to run as root with its sandbox
        self.log = open(Path(self.profile) / "chromium.log", "wb")
        # close_fds=False: fds 3 and 4 are made in the child (Python's own fds are not inheritable)
        self.proc = subprocess.Popen(args, preexec_fn=fds, close_fds=False, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=self.log)
        os.close(to_child_r)
        os.close(from_child_w)
        self._id = 0
        self._replies: dict = {}
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.session = None
        targets = self.call("Target.getTargets")["targetInfos"]
        page = next((t for t in targets if t["type"] == "page"), None)
        tid = page["targetId"] if page else self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=tid, flatten=True)["sessionId"]
        self.call("Page.enable")
        self.call("Runtime.enable")
        self.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1,
                  mobile=False)

    def _read(self) -> None:
        buf = b""
        while True:
            chunk = os.read(self._from_child, 1 << 16)
            if not chunk:
                break
            buf += chunk
            *msgs, buf = buf.split(b"\0")
            for m in msgs:  # the messages of this chunk
                d = json.loads(m)
                if "id" in d:
                    with self._cond:
                        self._replies[d["id"]] = d
                        self._cond.notify_all()
        with self._cond:
            self._replies[-1] = {"error": {"message": "the browser closed its pipe"}}
            self._cond.notify_all()

    def call(self, method: str, **params):
        self._id += 1
        i = self._id
        msg = {"id": i, "method": method, "params": params}
        if self.session and not method.startswith("Target."):
            msg["sessionId"] = self.session
        os.write(self._to_child, json.dumps(msg).encode() + b"\0")
        end = time.monotonic() + self.timeout
        with self._cond:
            while i not in self._replies and -1 not in self._replies:
                if not self._cond.wait(timeout=max(end - time.monotonic(), 0)) and time.monotonic() >= end:
                    raise BrowserError(f"{method}: no reply in {self.timeout} s")
            d = self._replies.pop(i, None) or self._replies[-1]
        if "error" in d:
            raise BrowserError(f"{method}: {d['error'].get('message')}")
        return d.get("result", {})

    def goto(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def eval(self, expression: str):
        r = self.call("Runtime.evaluate", expression=expression, awaitPromise=True, returnByValue=True)
        if "exceptionDetails" in r:
            raise BrowserError(f"page error: {r['exceptionDetails'].get('exception', {}).get('description')}")
        return r["result"].get("value")

    def wait_for(self, expression: str, timeout_s: float = 30.0, what: str = ""):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:  # polls, bounded in time
            v = self.eval(expression)
            if v:
                return v
            time.sleep(0.05)
        raise BrowserError(f"timed out after {timeout_s} s waiting for {what or expression}")

    def mouse(self, kind: str, x: float, y: float, button: str = "left", buttons: int = 0,
              clicks: int = 1) -> None:
        self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button=button, buttons=buttons,
                  clickCount=clicks)

    def drag(self, x0: float, y0: float, x1: float, y1: float, steps: int = 8) -> None:
        self.mouse("mouseMoved", x0, y0, button="none")
        self.mouse("mousePressed", x0, y0, buttons=1)
        for k in range(1, steps + 1):  # a few intermediate positions, as a hand would
            t = k / steps
            self.mouse("mouseMoved", x0 + t * (x1 - x0), y0 + t * (y1 - y0), buttons=1)
        self.mouse("mouseReleased", x1, y1)

    def click(self, x: float, y: float) -> None:
        self.mouse("mouseMoved", x, y, button="none")
        self.mouse("mousePressed", x, y, buttons=1)
        self.mouse("mouseReleased", x, y)

    def screenshot(self, path: Path) -> Path:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        Path(path).write_bytes(base64.b64decode(data))
        return Path(path)

    def close(self) -> None:
        try:
            self.call("Browser.close")
        except BrowserError:
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()  # our own child, by its handle
            self.proc.wait()
        for fd in (self._to_child, self._from_child):
            try:
                os.close(fd)
            except OSError:
                pass
        self.log.close()
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
