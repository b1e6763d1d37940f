"""Serving the bench: ``flexjoint app`` (docs/app.md).

The web server runs in the ``flexjoint`` process itself (Werkzeug's threaded server under
Dash's Flask application), on 127.0.0.1 by default. SIGINT (Ctrl-C) and SIGTERM stop it:
the server shuts down, a running tuner is asked to save and stop, and the command exits
with status 0. Requests whose ``Host`` (or ``Origin``) is not the address served are
refused (403), so a web page elsewhere cannot reach the bench through DNS rebinding.
"""

from __future__ import annotations

import argparse
import errno
import ipaddress
import signal
import socket
import sys
import threading
import webbrowser
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..errors import ConfigError

__all__ = ["DEFAULT_PORT", "AppServer", "add_app_arguments", "run_app", "serve"]

#: Port of ``flexjoint app`` unless ``--port`` is given.
DEFAULT_PORT = 8050
#: Install hint when the optional extra is missing.
INSTALL = "pip install 'flexjoint[app]'"


def _require_dash() -> None:
    try:
        import dash  # noqa: F401
        import werkzeug  # noqa: F401
    except ImportError:
        raise ConfigError(f"flexjoint app needs Dash: {INSTALL}") from None


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine only (``127.0.0.0/8``, ``::1``, ``localhost``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _allowed_hosts(host: str, port: int) -> set[str] | None:
    """``Host`` header values the server answers; ``None`` (any) when bound to a public address."""
    if not is_loopback(host):
        return None
    names = {host, "localhost", "127.0.0.1", "[::1]"}
    if ":" in host and not host.startswith("["):
        names.add(f"[{host}]")
    return {f"{n}:{port}" for n in names} | (names if port == 80 else set())


class AppServer:
    """The bench's HTTP server, started in a background thread.

    Parameters
    ----------
    app : dash.Dash
        The application (:func:`flexjoint.app.create_app`).
    host : str
        Address to bind (127.0.0.1 by default).
    port : int
        Port (0 picks a free one; :attr:`port` tells which).

    Raises
    ------
    ConfigError
        If the address cannot be bound (port in use, bad address).
    """

    def __init__(self, app: Any, host: str = "127.0.0.1", port: int = DEFAULT_PORT) -> None:
        _require_dash()
        from flask import abort, request
        from werkzeug.serving import WSGIRequestHandler, make_server

        class _QuietHandler(WSGIRequestHandler):
            """No line per request on standard error (errors are still reported)."""

            def log_request(self, code: Any = "-", size: Any = "-") -> None:
                pass

        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ConfigError(f"--port must be a whole number in [0, 65535], got {port!r}")
        self.app = app
        # Bound here (Werkzeug would print and exit on a busy port): a clear error instead.
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((host.strip("[]"), port))
            sock.listen(128)
            self._server = make_server(host, port, app.server, threaded=True, request_handler=_QuietHandler,
                                       fd=sock.fileno())
        except (OSError, ValueError) as exc:
            in_use = getattr(exc, "errno", None) == errno.EADDRINUSE
            hint = "; give another --port (0 picks a free one)" if in_use else ""
            reason = getattr(exc, "strerror", None) or exc
            raise ConfigError(f"cannot serve on {host}:{port}: {reason}{hint}") from None
        finally:
            sock.close()  # the server holds its own descriptor of the socket
        self.host = host
        self.port = int(self._server.port)
        allowed = _allowed_hosts(host, self.port)
        origins = None if allowed is None else {f"http://{h}" for h in allowed}

        def check_host() -> None:
            if allowed is not None and request.host not in allowed:
                abort(403)
            origin = request.headers.get("Origin")
            if origins is not None and origin is not None and origin not in origins:
                abort(403)

        if not getattr(app.server, "_flexjoint_host_check", False):
            app.server.before_request(check_host)
            app.server._flexjoint_host_check = True
        self._thread = threading.Thread(target=self._server.serve_forever, name="flexjoint-app-server",
                                        daemon=True)

    @property
    def url(self) -> str:
        """The page's address."""
        host = f"[{self.host}]" if ":" in self.host and not self.host.startswith("[") else self.host
        shown = "127.0.0.1" if host in ("0.0.0.0", "[::]") else host
        return f"http://{shown}:{self.port}/"

    def start(self) -> AppServer:
        """Serve in a background thread."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving, then stop a running tuner (it saves its episodes)."""
        if self._thread.is_alive():
            self._server.shutdown()
            self._thread.join(10.0)
        self._server.server_close()
        job = getattr(self.app, "bench_job", None)
        if job is not None:
            job.stop()

    def __enter__(self) -> AppServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def serve(app: Any, host: str = "127.0.0.1", port: int = DEFAULT_PORT, *, open_browser: bool = True,
          on_ready: Callable[[AppServer], None] | None = None) -> int:
    """Serve ``app`` until SIGINT or SIGTERM; return the exit status (0).

    Must run in the main thread (it installs the two signal handlers, and restores the
    previous ones before returning).
    """
    server = AppServer(app, host, port)
    stop = threading.Event()

    def handler(signum: int, frame: Any) -> None:
        stop.set()

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.start()
        print(f"flexjoint app: serving {server.url} (Ctrl-C or SIGTERM stops it)", flush=True)
        if not is_loopback(host):
            print(f"flexjoint: warning: {host} is not a loopback address: anyone who can reach this machine "
                  "can use the bench and write files in its folder", file=sys.stderr, flush=True)
        if on_ready is not None:
            on_ready(server)
        if open_browser:
            threading.Thread(target=webbrowser.open, args=(server.url,), daemon=True).start()
        while not stop.wait(0.5):
            pass
        print("flexjoint app: stopping", flush=True)
    finally:
        server.stop()
        for s, h in previous.items():
            signal.signal(s, h)
    return 0


def add_app_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ``flexjoint app`` options to ``p``."""
    from .._validate import path_arg
    from .bench import bench_controllers

    p.add_argument("--host", default="127.0.0.1", help="address to serve on (loopback only by default)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help="port; 0 picks a free one")
    p.add_argument("--no-browser", action="store_true", help="do not open the page in a web browser")
    p.add_argument("--dir", type=path_arg, default="flexjoint-app", metavar="DIR",
                   help="folder for the studies of the Tune button and the exported gains files "
                        "(the page only sends file names)")
    p.add_argument("--plant", type=path_arg, default="paper", metavar="paper|FILE.toml",
                   help="plant parameters: 'paper' or a TOML file of g, m, l, I_l, I_m, k, mu")
    p.add_argument("--controller", default="fuzzy-fuzzy", choices=bench_controllers(),
                   help="controller shown first")


def run_app(args: argparse.Namespace) -> int:
    """Run ``flexjoint app``; return the exit status."""
    _require_dash()
    from ..plant import load_plant
    from . import bench
    from .web import create_app

    plant = load_plant(args.plant)
    folder = Path(args.dir)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"--dir {args.dir!r} exists and is not a folder; give another --dir")
    app = create_app(plant=plant, plant_source=str(args.plant), folder=folder, controller=args.controller)
    print("flexjoint app: preparing the simulator (the first start compiles it)…", flush=True)
    controls = bench.controller_controls(args.controller)
    settings = bench.BenchSettings(args.controller, controls.defaults(), plant=plant)
    bench.run_bench(settings)
    return serve(app, args.host, args.port, open_browser=not args.no_browser)


def main(argv: Sequence[str] | None = None) -> int:  # pragma: no cover - the CLI's entry is flexjoint.cli
    """Stand-alone ``flexjoint app``."""
    from ..cli import main as cli_main

    return cli_main(["app", *(argv or [])])
