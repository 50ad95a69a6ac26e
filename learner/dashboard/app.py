"""The dashboard's ASGI app (Starlette): the page, static files, JSON views and a server-sent event stream.

Routes: ``/`` the page; ``/static/...`` its script and style (package data) and
``plotly.min.js`` from the installed ``plotly`` package (nothing comes from the internet);
``/api/snapshot`` everything at once; ``/api/events`` the live stream; ``/api/evaluation/N``
and ``/api/law/HASH`` one evaluation's trace and spectra; ``POST /api/loop/K/ACTION``
the control actions (only with ``--allow-control`` and the token).
"""

from __future__ import annotations

import asyncio
import json
import secrets
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import uvicorn
from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, PlainTextResponse, Response, StreamingResponse
from starlette.routing import Route
from starlette.types import ASGIApp, Receive, Scope, Send

from learner.dashboard import control
from learner.dashboard.hub import Cursor, Hub, clean
from learner.dashboard.views import evaluation_detail

STATIC = Path(__file__).parent / "static"
TOKEN_HEADER = "x-lgpc-token"
TOKEN_COOKIE = "lgpc_token"
KEEPALIVE_S = 10.0
WAKE_S = 0.5
"""A quiet event stream wakes this often to notice a shutdown (so streams end before the server stops)."""


def plotly_js() -> Path:
    """plotly.min.js as the ``plotly`` Python package ships it."""
    import plotly

    return Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


@dataclass(frozen=True)
class Access:
    """Who may do what: reads need the token off loopback; control needs --allow-control and the token."""

    token: str | None
    reads_need_token: bool
    allow_control: bool

    def matches(self, given: str | None) -> bool:
        return self.token is not None and given is not None and secrets.compare_digest(given, self.token)


class TokenGate:
    """ASGI middleware: off loopback every request needs the token (query, cookie or header)."""

    def __init__(self, app: ASGIApp, access: Access) -> None:
        self.app = app
        self.access = access

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and self.access.reads_need_token:
            request = Request(scope)
            if not (
                self.access.matches(request.query_params.get("token"))
                or self.access.matches(request.cookies.get(TOKEN_COOKIE))
                or self.access.matches(request.headers.get(TOKEN_HEADER))
            ):
                response = PlainTextResponse(
                    "this dashboard needs its token: open the URL printed at start", 403
                )
                await response(scope, receive, send)
                return
        await self.app(scope, receive, send)


class DashboardServer(uvicorn.Server):
    """uvicorn's server that first ends the dashboard's event streams when told to stop."""

    def __init__(self, config: uvicorn.Config, hub: Hub) -> None:
        super().__init__(config)
        self.hub = hub

    def handle_exit(self, sig: int, frame: Any) -> None:
        self.hub.closing = True
        super().handle_exit(sig, frame)


def build_app(hub: Hub, access: Access) -> Starlette:
    """The app serving ``hub``'s state; its lifespan runs the poller and the loop watchers."""

    def json_response(data: Any, status_code: int = 200) -> JSONResponse:
        return JSONResponse(clean(data), status_code=status_code)

    async def page(request: Request) -> Response:
        response = FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})
        given = request.query_params.get("token")
        if access.matches(given):
            response.set_cookie(TOKEN_COOKIE, str(given), httponly=True, samesite="strict")
        return response

    async def static(request: Request) -> Response:
        name = request.path_params["name"]
        if name == "plotly.min.js":
            return FileResponse(plotly_js(), media_type="text/javascript")
        path = STATIC / name
        if name not in {p.name for p in STATIC.iterdir()} or name == "index.html":
            return PlainTextResponse(f"no static file {name}", status_code=404)
        return FileResponse(path)

    async def snapshot(request: Request) -> Response:
        return json_response(
            {
                "campaign": hub.summary,
                "evaluations": hub.evaluations,
                "current": hub.current,
                "loops": hub.loops(),
                "control": access.allow_control,
            }
        )

    async def events(request: Request) -> Response:
        async def stream() -> AsyncIterator[str]:
            cursor = Cursor()
            yield f"retry: 1000\nevent: hello\ndata: {json.dumps({'control': access.allow_control})}\n\n"
            quiet_s = 0.0
            while not hub.closing:
                changed = hub.changed_event()
                for name, data in hub.delta(cursor):
                    yield f"event: {name}\ndata: {json.dumps(clean(data), allow_nan=False)}\n\n"
                    quiet_s = 0.0
                try:
                    await asyncio.wait_for(changed.wait(), WAKE_S)
                except TimeoutError:
                    quiet_s += WAKE_S
                    if quiet_s >= KEEPALIVE_S:
                        quiet_s = 0.0
                        yield ": keepalive\n\n"

        return StreamingResponse(
            stream(),
            media_type="text/event-stream",
            headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
        )

    async def evaluation(request: Request) -> Response:
        try:
            idx = int(request.path_params["idx"])
        except ValueError:
            return json_response({"error": "an evaluation index is an integer"}, 400)
        detail = await asyncio.to_thread(evaluation_detail, hub.reader, idx)
        if detail is None:
            return json_response({"error": f"no evaluation {idx} in the store"}, 404)
        return json_response(detail)

    async def law(request: Request) -> Response:
        law_hash = request.path_params["law_hash"]
        idx = await asyncio.to_thread(hub.reader.evaluation_of_law, law_hash)
        if idx is None:
            return json_response({"error": f"no evaluation of law {law_hash} in the store"}, 404)
        detail = await asyncio.to_thread(evaluation_detail, hub.reader, idx)
        return json_response(detail)

    async def loop_action(request: Request) -> Response:
        if not access.allow_control:
            return json_response(
                {"ok": False, "message": "control is off: start lgpc dashboard --allow-control"}, 403
            )
        if not access.matches(request.headers.get(TOKEN_HEADER)):
            return json_response({"ok": False, "message": "wrong or missing token (printed at start)"}, 403)
        try:
            watcher = hub.watchers[int(request.path_params["k"])]
        except (ValueError, IndexError):
            return json_response({"ok": False, "message": "no such loop"}, 404)
        outcome = await asyncio.to_thread(control.act, watcher.endpoint, request.path_params["action"])
        # The loop's refusal (lease held, not in FAULT) is its answer, not an HTTP error: 200, ok false.
        return json_response({"ok": outcome.ok, "message": outcome.message})

    @asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        for watcher in hub.watchers:
            watcher.start()
        hub.refresh_store()
        task = asyncio.create_task(hub.run())
        try:
            yield
        finally:
            task.cancel()
            for watcher in hub.watchers:
                watcher.stop()

    app = Starlette(
        routes=[
            Route("/", page),
            Route("/static/{name}", static),
            Route("/api/snapshot", snapshot),
            Route("/api/events", events),
            Route("/api/evaluation/{idx}", evaluation),
            Route("/api/law/{law_hash}", law),
            Route("/api/loop/{k}/{action}", loop_action, methods=["POST"]),
        ],
        lifespan=lifespan,
        middleware=[Middleware(TokenGate, access=access)],
    )

    return app
