"""The ``dde-edit`` command: a local web app over :class:`stages.edit.EditSession`.

    dde-edit input=<mesh> [pipeline overrides] [--port N] [--no-browser]

Python's standard ``http.server`` (a ``ThreadingHTTPServer``) bound to 127.0.0.1 only,
serving one static page (``stages/edit_static/``: the parameter-space view in SVG, the
3D view in a small vendored WebGL module, nothing fetched from elsewhere) and a JSON API:

=====================  ==========================================================
``GET  /api/chart``     the chart's uv, faces and original border (drawn once)
``GET  /api/state``     the current polygon, band triangulation and 3D mesh
``POST /api/edit``      ``{"polygon": [[u, v], ...]}``: move the border there
``POST /api/offset``    ``{"distance_mean_edges": d}``: offset the whole border
``POST /api/undo``      back one good state; ``/api/redo`` forward one
``POST /api/save``      ``{"output_dir": path?}``: polygon + replayed run
=====================  ==========================================================

A refused edit answers 422 with ``{"error": <message>, "state": <the kept state>}``.
Requests whose ``Host`` is not the loopback address and port are refused (a web page
elsewhere cannot reach the server through a DNS name that resolves to 127.0.0.1), and
a POST must send ``Content-Type: application/json`` (no cross-site form posts).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

from dde.errors import DDEError

STATIC = Path(__file__).resolve().parent / "edit_static"
TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
         ".css": "text/css; charset=utf-8", ".txt": "text/plain; charset=utf-8"}
MAX_BODY_BYTES = 16 << 20  # a polygon of a million points fits (bytes)


def make_handler(session, out_dir: Path):
    """The request handler class bound to one session and its default run directory."""
    from .edit import EditRefused
    from .io import json_default

    class Handler(BaseHTTPRequestHandler):
        server_version = "dde-edit"

        def log_message(self, fmt, *args):  # quiet: the terminal shows the URL and errors only
            pass

        def _send(self, code: int, body: bytes, ctype: str) -> None:
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Content-Type-Options", "nosniff")
            self.end_headers()
            self.wfile.write(body)

        def _json(self, code: int, data) -> None:
            self._send(code, json.dumps(data, default=json_default).encode("utf-8"), "application/json")

        def _host_ok(self) -> bool:
            host = self.headers.get("Host", "")
            port = self.server.server_address[1]
            return host in (f"127.0.0.1:{port}", f"localhost:{port}")

        def do_GET(self):  # noqa: N802 (http.server's name)
            if not self._host_ok():
                return self._json(HTTPStatus.FORBIDDEN, {"error": "wrong Host header"})
            path = self.path.split("?", 1)[0]
            if path == "/api/chart":
                return self._json(200, session.chart_view())
            if path == "/api/state":
                return self._json(200, session.view())
            name = "index.html" if path in ("/", "/index.html") else path[len("/static/"):] \
                if path.startswith("/static/") else None
            files = {p.name: p for p in STATIC.iterdir() if p.is_file()}
            if name not in files:  # only the files of edit_static/, by name
                return self._json(HTTPStatus.NOT_FOUND, {"error": f"no such page: {path}"})
            f = files[name]
            self._send(200, f.read_bytes(), TYPES.get(f.suffix, "application/octet-stream"))

        def do_POST(self):  # noqa: N802
            if not self._host_ok():
                return self._json(HTTPStatus.FORBIDDEN, {"error": "wrong Host header"})
            if self.headers.get("Content-Type", "").split(";")[0].strip() != "application/json":
                return self._json(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, {"error": "send application/json"})
            try:
                n = int(self.headers.get("Content-Length", "0"))
            except ValueError:
                n = -1
            if not 0 <= n <= MAX_BODY_BYTES:
                return self._json(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, {"error": "bad request size"})
            try:
                body = json.loads(self.rfile.read(n) or b"{}")
                if not isinstance(body, dict):
                    raise ValueError("not an object")
            except ValueError as exc:
                return self._json(HTTPStatus.BAD_REQUEST, {"error": f"bad JSON: {exc}"})
            path = self.path.split("?", 1)[0]
            try:
                if path == "/api/edit":
                    session.edit(body.get("polygon"))
                elif path == "/api/offset":
                    session.offset(body.get("distance_mean_edges"))
                elif path == "/api/undo":
                    session.undo()
                elif path == "/api/redo":
                    session.redo()
                elif path == "/api/save":
                    dest = Path(body.get("output_dir") or out_dir)
                    return self._json(200, {"saved": session.save(dest), "state": session.view()})
                else:
                    return self._json(HTTPStatus.NOT_FOUND, {"error": f"no such action: {path}"})
            except EditRefused as exc:
                return self._json(422, {"error": exc.message, "state": session.view()})
            except DDEError as exc:  # save: the replayed run failed (the session is unchanged)
                return self._json(422, {"error": str(exc), "state": session.view()})
            return self._json(200, session.view())

    return Handler


class EditServer:
    """The app on ``127.0.0.1:port`` (``port=0``: a free one), served from a thread."""

    def __init__(self, session, out_dir: str | Path, port: int = 0):
        self.httpd = ThreadingHTTPServer(("127.0.0.1", int(port)), make_handler(session, Path(out_dir)))
        self.httpd.daemon_threads = True
        self.thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/"

    def start(self) -> "EditServer":
        self.thread = threading.Thread(target=self.httpd.serve_forever, name="dde-edit", daemon=True)
        self.thread.start()
        return self

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def _has_browser() -> bool:
    """A graphical browser can be opened: a desktop session (a text browser that the
    ``webbrowser`` module might pick would take over the terminal)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns the exit status."""
    from .api import compose_config
    from .cli import _quote_paths
    from .edit import EditSession

    ap = argparse.ArgumentParser(prog="dde-edit", description="Edit a scan's border in its chart's parameter "
                                 "space, in the browser (Lévy 2003, step 7). Other arguments are "
                                 "dde-pipeline overrides: input=<mesh> (required), extrapolate.borders=[id], ...")
    ap.add_argument("--port", type=int, default=0, help="port on 127.0.0.1 (default: a free one)")
    ap.add_argument("--no-browser", action="store_true", help="do not open a browser")
    args, overrides = ap.parse_known_args(sys.argv[1:] if argv is None else argv)
    if not any(o.startswith("input=") for o in overrides):
        print("dde-edit: error: no input mesh given: run `dde-edit input=<mesh>`", file=sys.stderr)
        return 2
    overrides = _quote_paths(overrides)
    try:
        cfg = compose_config(["extrapolate=polygon", *overrides])
        print(f"dde-edit: preparing {cfg.input} (the stages before extrapolate and the border's chart, "
              "once) ...", flush=True)
        session = EditSession(cfg, overrides)
    except DDEError as exc:
        print(f"dde-edit: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except Exception as exc:  # Hydra's override errors and the like
        print(f"dde-edit: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    out_dir = Path(str(cfg.output_dir))
    try:
        server = EditServer(session, out_dir, args.port)
    except OSError as exc:
        print(f"dde-edit: error: cannot listen on 127.0.0.1:{args.port}: {exc}", file=sys.stderr)
        return 2
    print(f"dde-edit: border {session.border} of {session.input} ({session.original.shape[0]} edges, "
          f"chart of {session.rings} rings), ready in {session.startup_seconds:.2f} s")
    print(f"dde-edit: saves go to {out_dir}")
    print(f"dde-edit: open {server.url}  (Ctrl-C to stop)", flush=True)
    if not args.no_browser and _has_browser():
        import webbrowser
        threading.Timer(0.3, lambda: webbrowser.open(server.url)).start()
    try:
        server.httpd.serve_forever()
    except KeyboardInterrupt:
        print("\ndde-edit: stopped")
    finally:
        server.httpd.server_close()
    return 0


def entry() -> None:
    sys.exit(main())


if __name__ == "__main__":
    entry()
