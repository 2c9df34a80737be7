"""``embryo serve``: the study server, an aiohttp application on a lab's own machine.

It serves the site's files and three JSON calls of the page (see
:mod:`toolkit.online.sessions`):

``POST /api/start``
    ``{participant, session, browser, info}``: the session's schedule from where it stands;
``POST /api/trial``
    one finished trial (its identity, key, timing and the key presses since the last one);
``POST /api/end``
    the end of the part.

A refused call answers 4xx with ``{"error": one line}`` and writes nothing. The file calls
run in worker threads, so one participant's ``fsync`` never holds up another's page.
"""

from __future__ import annotations

import asyncio
import json
import os
from collections.abc import Awaitable, Callable, Mapping
from pathlib import Path
from typing import Any

from toolkit.errors import InputError

MAX_BODY = 256 * 1024
"""Largest request body accepted, bytes."""


def make_app(site: str | os.PathLike[str], data: str | os.PathLike[str],
             stimuli: str | os.PathLike[str] | None = None) -> Any:
    """The aiohttp application serving ``site`` with its data in ``data`` (the stimulus
    set: ``stimuli``, default the one the site was built from)."""
    from aiohttp import web

    from toolkit.online.sessions import Rejected, Study
    from toolkit.online.site import load_site

    root = Path(site).resolve()
    record = load_site(root)
    if Path(data).resolve().is_relative_to(root):
        raise InputError(f"--data {data} is inside the site {site}, whose files are served "
                         "to anyone; expected a data folder outside it")
    study = Study(record, data, stimuli)

    def call(method: Callable[[Mapping[str, Any]], dict[str, Any]]
             ) -> Callable[[Any], Awaitable[Any]]:
        async def handler(request: Any) -> Any:
            try:
                body = json.loads(await request.read())
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                return web.json_response({"error": f"the request is not JSON ({exc})"},
                                         status=400)
            if not isinstance(body, dict):
                return web.json_response({"error": "the request is not a JSON object"},
                                         status=400)
            try:
                answer = await asyncio.to_thread(method, body)
            except Rejected as exc:
                return web.json_response({"error": str(exc)}, status=exc.status)
            except InputError as exc:
                return web.json_response({"error": str(exc)}, status=409)
            return web.json_response(answer)
        return handler

    async def index(request: Any) -> Any:
        return web.FileResponse(root / "index.html")

    @web.middleware
    async def no_cache(request: Any, handler: Any) -> Any:
        response = await handler(request)
        if request.path.startswith("/api/") or request.path.endswith((".json", ".html", "/")):
            response.headers["Cache-Control"] = "no-store"
        return response

    app = web.Application(client_max_size=MAX_BODY, middlewares=[no_cache])
    app["study"] = study
    app.router.add_post("/api/start", call(study.start))
    app.router.add_post("/api/trial", call(study.save_trial))
    app.router.add_post("/api/end", call(study.end))
    app.router.add_get("/", index)
    app.router.add_static("/", root, follow_symlinks=False)
    return app


def serve(site: str | os.PathLike[str], data: str | os.PathLike[str], host: str = "127.0.0.1",
          port: int = 8000, ready: Callable[[str], None] | None = None,
          stimuli: str | os.PathLike[str] | None = None) -> None:
    """Serve ``site`` until interrupted; ``ready`` is told the address once it listens."""
    from aiohttp import web

    app = make_app(site, data, stimuli)

    async def main() -> None:
        runner = web.AppRunner(app, access_log=None)
        await runner.setup()
        listener = web.TCPSite(runner, host, port)
        await listener.start()
        bound = listener._server.sockets[0].getsockname()  # type: ignore[union-attr]
        if ready is not None:
            ready(f"http://{host}:{bound[1]}/")
        try:
            await asyncio.Event().wait()
        finally:
            await runner.cleanup()

    asyncio.run(main())


__all__ = ["make_app", "serve"]
