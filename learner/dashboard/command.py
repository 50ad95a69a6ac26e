"""``lgpc dashboard``: its options and its run function (clear one-line errors, exit 2, no traceback)."""

from __future__ import annotations

import argparse
import errno
import ipaddress
import os
import secrets
import socket
import sys
from typing import TYPE_CHECKING, Any

from learner.errors import LearnerError

if TYPE_CHECKING:
    from learner.dashboard.campaign import CampaignReader
    from learner.dashboard.loops import LoopWatcher

TOKEN_ENV = "LGPC_DASHBOARD_TOKEN"
"""Environment variable holding the token (needed to serve on a non-loopback address)."""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``dashboard`` to the ``lgpc`` subcommands."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "dashboard", help="a live web page of a campaign and its loops (docs/dashboard.md)"
    )
    parser.add_argument("--store", required=True, metavar="CAMPAIGN", help="the campaign's SQLite file")
    parser.add_argument(
        "--loop",
        action="append",
        default=[],
        metavar="tcp://HOST:PORT",
        help="a loop to watch (repeat for several)",
    )
    parser.add_argument("--port", type=int, default=8050, help="TCP port (0: a free one)")
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help=f"address to serve on; off loopback only with a token in ${TOKEN_ENV}",
    )
    parser.add_argument(
        "--allow-control", action="store_true", help="offer abort and reset, behind a token printed at start"
    )
    parser.add_argument(
        "--loop-timeout", type=float, default=3.0, metavar="S", help="seconds a loop has to answer status"
    )
    parser.add_argument(
        "--loop-poll",
        type=float,
        default=0.5,
        metavar="S",
        help="seconds between two status requests (>= 0.25)",
    )
    return parser


def is_loopback(host: str) -> bool:
    """True for localhost and 127.0.0.0/8 or ::1."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def choose_token(host: str, allow_control: bool, environ: dict[str, str]) -> str | None:
    """The token: $LGPC_DASHBOARD_TOKEN, else a random one with control; off loopback one is required."""
    given = environ.get(TOKEN_ENV) or None
    if given is not None and len(given) < 16:
        raise LearnerError(f"${TOKEN_ENV} is shorter than 16 characters; use e.g. `openssl rand -hex 16`")
    if not is_loopback(host) and given is None:
        raise LearnerError(
            f"--host {host} is not a loopback address; set a token first "
            f"(export {TOKEN_ENV}=$(openssl rand -hex 16)): every request then needs it"
        )
    if given is None and allow_control:
        return secrets.token_urlsafe(18)
    return given


def listen(host: str, port: int) -> socket.socket:
    """A listening socket on host:port, or a one-line error (port in use, address not here)."""
    if not 0 <= port <= 65535:
        raise LearnerError(f"--port {port}: give 0..65535 (0 picks a free port)")
    try:
        info = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except socket.gaierror as exc:
        raise LearnerError(f"--host {host}: {exc.strerror}") from None
    sock = socket.socket(info[0], socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(info[4])
        sock.listen(128)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise LearnerError(
                f"port {port} on {host} is in use; give another --port (or --port 0 for a free one)"
            ) from None
        raise LearnerError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
    return sock


def run(args: argparse.Namespace, argv: list[str] | None = None) -> int:
    """Check everything, serve until Ctrl-C or SIGTERM; LearnerError for bad input (exit 2)."""
    from learner.dashboard.campaign import CampaignReader
    from learner.dashboard.loops import LoopWatcher, probe

    if not args.loop_timeout > 0 or not args.loop_poll > 0:
        raise LearnerError("--loop-timeout and --loop-poll are seconds above 0")
    reader = CampaignReader(args.store)
    try:
        token = choose_token(args.host, args.allow_control, dict(os.environ))
        for endpoint in args.loop:
            probe(endpoint, args.loop_timeout)
        sock = listen(args.host, args.port)
        watchers = [LoopWatcher(endpoint, args.loop_poll, args.loop_timeout) for endpoint in args.loop]
        return _serve(reader, watchers, sock, args, token)
    finally:
        reader.close()


def _serve(
    reader: CampaignReader,
    watchers: list[LoopWatcher],
    sock: socket.socket,
    args: argparse.Namespace,
    token: str | None,
) -> int:
    import uvicorn

    from learner.dashboard.app import Access, DashboardServer, build_app
    from learner.dashboard.hub import Hub

    hub = Hub(reader, watchers)
    access = Access(
        token=token, reads_need_token=not is_loopback(args.host), allow_control=args.allow_control
    )
    app = build_app(hub, access)
    host, port = sock.getsockname()[:2]
    shown = f"[{host}]" if ":" in host else host
    url = f"http://{shown}:{port}/" + (f"?token={token}" if token else "")
    mode = "abort and reset allowed" if args.allow_control else "read-only"
    print(f"dashboard of {args.store} on {url} ({mode}; Ctrl-C stops it)", flush=True)
    if token is not None and args.allow_control:
        print(f"control token: {token}", flush=True)
    config = uvicorn.Config(
        app, log_level="warning", access_log=False, timeout_graceful_shutdown=1, lifespan="on"
    )
    try:
        DashboardServer(config, hub).run(sockets=[sock])
    except KeyboardInterrupt:
        pass
    finally:
        sock.close()
    print("dashboard stopped", file=sys.stderr)
    return 0
