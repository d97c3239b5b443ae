"""The studio's web server (aiohttp): the page, its files and its one API, in-process
with the session, the networks loaded once.

What it lets in:

* **one host** -- it listens on 127.0.0.1 unless told otherwise, and refuses any
  request whose ``Host`` header is not one of its own names with its port (a page on
  another site that resolves its own name to 127.0.0.1 cannot reach it);
* **one token** -- a random token made at launch is required on every request: in the
  URL it opens (``?token=``), then in a cookie the first page sets (``HttpOnly``,
  ``SameSite=Strict``) or in an ``X-Studio-Token`` header; a request that changes
  anything (POST) must carry the header, which another site's form cannot send;
* **small bodies** -- at most :data:`MAX_BODY` bytes (413 beyond);
* **known files only** -- the page's static files are an allow-list made at start,
  the model's files a fixed list of names of the current version; no path from a
  request is ever joined to a folder. The session reads the photo and OUT, and writes
  OUT only (Save) and its private working folder.
"""

from __future__ import annotations

import asyncio
import base64
import hashlib
import hmac
import json
import secrets
import socket
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aiohttp import hdrs, web

from autosweep_cad.errors import AutosweepError, BadInputError
from autosweep_cad.files.export import FILENAMES
from autosweep_cad.files.scripts import SCRIPT_FILENAMES
from autosweep_cad.pipeline.preview import OVERLAY_FILENAME, PREVIEW_FILENAME
from autosweep_cad.pipeline.studio.session import Session

__all__ = ["FILES", "MAX_BODY", "Running", "Studio", "allowed_hosts", "make_app", "start"]

#: The largest request body accepted: the page sends small JSON corrections.
MAX_BODY = 1 << 20
STATIC = Path(__file__).with_name("static")
#: The files of a version the page may fetch or download (``GET /files/NAME``).
FILES = frozenset({*FILENAMES.values(), OVERLAY_FILENAME, PREVIEW_FILENAME, *SCRIPT_FILENAMES})
CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".png": "image/png",
    ".glb": "model/gltf-binary",
    ".step": "model/step",
    ".stl": "model/stl",
    ".3mf": "model/3mf",
    ".json": "application/json",
    ".py": "text/x-python; charset=utf-8",
    ".md": "text/markdown; charset=utf-8",
}
#: three.js and its add-ons, vendored under static/vendor/three/ (see its README.md).
IMPORTMAP = json.dumps(
    {
        "imports": {
            "three": "/static/vendor/three/three.module.js",
            "three/addons/": "/static/vendor/three/addons/",
        }
    }
)
TOKEN_HEADER = "X-Studio-Token"
_WILDCARDS = {"", "0.0.0.0", "::"}


def allowed_hosts(host: str, port: int) -> frozenset[str]:
    """The ``Host`` headers this server answers: its loopback names and the host it was
    told to listen on (with this machine's own names when that is every interface)."""
    names = {"127.0.0.1", "localhost", "[::1]"}
    if host not in _WILDCARDS:
        names.add(f"[{host}]" if ":" in host else host)
    else:
        names.update({socket.gethostname(), socket.getfqdn()})
    return frozenset(f"{n.lower()}:{port}" for n in names)


@dataclass
class Guard:
    token: str
    hosts: frozenset[str]
    cookie: str

    def token_ok(self, given: str | None) -> bool:
        return given is not None and hmac.compare_digest(given.encode(), self.token.encode())


class Studio:
    """The server's state: the session, what the page last read of it, one correction at
    a time (in a worker thread, so the page's reads are answered meanwhile)."""

    def __init__(self, session: Session, guard: Guard) -> None:
        self.session = session
        self.guard = guard
        self.lock = asyncio.Lock()
        self.worker = ThreadPoolExecutor(1, thread_name_prefix="studio")
        self.busy = False
        self._views: dict[int, tuple[dict[str, Any], bytes]] = {}
        self._shown = 0
        self.photo = b""

    def prepare(self) -> None:
        """Everything the page reads of the current version, made once (in the worker)."""
        from autosweep_cad.pipeline.studio.view import describe, photo_png, tint_png

        if not self.photo:
            self.photo = photo_png(self.session.image)
        now = self.session.current
        if now.number not in self._views:
            self._views[now.number] = (describe(self.session, now), tint_png(now.work.masks))
            # The views of the versions the session still holds (undo can reach them),
            # never by number alone: after an undo the current version is an old one.
            kept = set(self.session.numbers)
            for old in [n for n in self._views if n not in kept]:
                del self._views[old]
        self._shown = now.number

    def _view(self) -> tuple[dict[str, Any], bytes]:
        # A read that comes while a correction is being made shows the last version ready.
        return self._views.get(self.session.current.number) or self._views[self._shown]

    def state(self, message: str | None = None, error: str | None = None) -> dict[str, Any]:
        s = self.session
        view = self._view()[0]
        return {
            **view,
            "can_undo": s.can_undo,
            "can_redo": s.can_redo,
            "saved": s.saved == s.current.number,
            "has_saved": s.saved is not None,
            "busy": self.busy,
            "message": message,
            "error": error,
        }

    def tint(self) -> bytes:
        return self._view()[1]

    def act(self, doc: Any) -> str:
        from autosweep_cad.pipeline.studio.actions import act

        message = act(self.session, doc)
        self.prepare()
        return message


STUDIO: web.AppKey[Studio] = web.AppKey("studio", Studio)
CSP: web.AppKey[str] = web.AppKey("csp", str)
STATIC_FILES: web.AppKey[dict[str, StaticFile]] = web.AppKey("static", dict)


def _refuse(status: int, text: str) -> web.Response:
    return web.Response(status=status, text=text + "\n", content_type="text/plain")


def _secured(resp: web.StreamResponse, csp: str) -> web.StreamResponse:
    resp.headers["Content-Security-Policy"] = csp
    resp.headers["X-Content-Type-Options"] = "nosniff"
    resp.headers["Referrer-Policy"] = "no-referrer"
    resp.headers["X-Frame-Options"] = "DENY"
    # Nothing is kept by the browser, but the page's static files (see _static).
    resp.headers.setdefault("Cache-Control", "no-store")
    return resp


def _csp() -> str:
    digest = base64.b64encode(hashlib.sha256(IMPORTMAP.encode()).digest()).decode()
    return (
        f"default-src 'none'; script-src 'self' 'sha256-{digest}'; style-src 'self'; "
        "img-src 'self' blob: data:; connect-src 'self' blob: data:; base-uri 'none'; "
        "form-action 'none'; frame-ancestors 'none'"
    )


@web.middleware
async def _guard(request: web.Request, handler) -> web.StreamResponse:
    refusal = _refusal(request)
    if refusal is not None:
        return _secured(refusal, request.app[CSP])
    try:
        resp = await handler(request)
    except web.HTTPException as err:
        resp = _refuse(err.status, err.reason)
    return _secured(resp, request.app[CSP])


def _refusal(request: web.Request) -> web.Response | None:
    """The answer to a request the guard refuses (see the module docstring), else None."""
    guard = request.app[STUDIO].guard
    host = request.headers.get(hdrs.HOST, "").lower()
    if host not in guard.hosts:
        return _refuse(403, f"refused: Host {host[:80]!r} is not this studio's address")
    if request.content_length is not None and request.content_length > MAX_BODY:
        return _refuse(413, f"refused: the body is over {MAX_BODY} bytes")
    header = request.headers.get(TOKEN_HEADER)
    given = header or request.query.get("token") or request.cookies.get(guard.cookie)
    if not guard.token_ok(given):
        return _refuse(403, "refused: this studio's token is missing or wrong (open the URL it printed)")
    if request.method not in (hdrs.METH_GET, hdrs.METH_HEAD) and not guard.token_ok(header):
        return _refuse(403, f"refused: a change needs the token in the {TOKEN_HEADER} header")
    return None


async def _index(request: web.Request) -> web.StreamResponse:
    studio = request.app[STUDIO]
    page = (STATIC / "index.html").read_text()
    page = page.replace("{{TOKEN}}", studio.guard.token).replace("{{IMPORTMAP}}", IMPORTMAP)
    resp = web.Response(text=page, content_type="text/html")
    resp.set_cookie(studio.guard.cookie, studio.guard.token, httponly=True, samesite="Strict", path="/")
    return resp


@dataclass(frozen=True)
class StaticFile:
    """A static file of the page, read once at start, and its entity tag."""

    body: bytes
    content_type: str
    etag: str

    @classmethod
    def read(cls, path: Path) -> StaticFile:
        body = path.read_bytes()
        return cls(body, _type(path), '"' + hashlib.sha256(body).hexdigest()[:32] + '"')


async def _static(request: web.Request) -> web.StreamResponse:
    """A static file, which the browser may keep and must check again on each load
    (``no-cache`` with its ETag): a reload then costs a 304 for each, not the 2 MB of
    three.js sent and compiled anew. Nothing else the server sends is kept."""
    file = request.app[STATIC_FILES].get(request.match_info["path"])
    if file is None:
        return _refuse(404, "no such file")
    headers = {hdrs.ETAG: file.etag, hdrs.CACHE_CONTROL: "no-cache"}
    if file.etag in (t.strip() for t in request.headers.get(hdrs.IF_NONE_MATCH, "").split(",")):
        return web.Response(status=304, headers=headers)
    return web.Response(body=file.body, content_type=None, headers={**headers, hdrs.CONTENT_TYPE: file.content_type})


def _type(path: Path) -> str:
    return CONTENT_TYPES.get(path.suffix.lower(), "application/octet-stream")


async def _state(request: web.Request) -> web.StreamResponse:
    return web.json_response(request.app[STUDIO].state())


async def _photo(request: web.Request) -> web.StreamResponse:
    return web.Response(body=request.app[STUDIO].photo, content_type="image/png")


async def _masks(request: web.Request) -> web.StreamResponse:
    return web.Response(body=request.app[STUDIO].tint(), content_type="image/png")


async def _file(request: web.Request) -> web.StreamResponse:
    name = request.match_info["name"]
    if name not in FILES:
        return _refuse(404, "no such file")
    studio = request.app[STUDIO]
    version = studio.session.current
    path = version.folder / name
    if not path.is_file():  # a file the page does not show: written when first asked for
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(studio.worker, studio.session.complete, version)
    if not path.is_file():
        return _refuse(404, "no such file in this version")
    headers = {hdrs.CONTENT_TYPE: _type(path)}
    if request.query.get("download"):
        headers[hdrs.CONTENT_DISPOSITION] = f'attachment; filename="{studio.session.name}_{name}"'
    return web.Response(body=path.read_bytes(), headers=headers)


async def _op(request: web.Request) -> web.StreamResponse:
    studio = request.app[STUDIO]
    try:
        doc = await request.json()
    except web.HTTPRequestEntityTooLarge:
        return _refuse(413, f"refused: the body is over {MAX_BODY} bytes")
    except ValueError:
        return web.json_response(studio.state(error="The request is not JSON."), status=400)
    async with studio.lock:
        studio.busy = True
        try:
            loop = asyncio.get_running_loop()
            message = await loop.run_in_executor(studio.worker, studio.act, doc)
        except AutosweepError as err:
            return web.json_response(studio.state(error=f"{err}."), status=400)
        except Exception as err:  # a bug: the page says so, the last good model stays
            text = f"Internal error ({type(err).__name__}: {err}); the last good model is kept."
            return web.json_response(studio.state(error=text), status=500)
        finally:
            studio.busy = False
    return web.json_response(studio.state(message=message))


def make_app(studio: Studio) -> web.Application:
    app = web.Application(middlewares=[_guard], client_max_size=MAX_BODY)
    app[STUDIO] = studio
    app[CSP] = _csp()
    app[STATIC_FILES] = {
        p.relative_to(STATIC).as_posix(): StaticFile.read(p)
        for p in sorted(STATIC.rglob("*"))
        if p.is_file() and p.name != "index.html"
    }
    app.router.add_get("/", _index)
    app.router.add_get("/static/{path:.+}", _static)
    app.router.add_get("/api/state", _state)
    app.router.add_post("/api/op", _op)
    app.router.add_get("/photo.png", _photo)
    app.router.add_get("/masks.png", _masks)
    app.router.add_get("/files/{name}", _file)
    return app


class Running:
    """A studio serving in a background thread: ``url`` opens the page; :meth:`stop`."""

    def __init__(self, session: Session, host: str, port: int) -> None:
        self.session = session
        self.host = host
        self.token = secrets.token_urlsafe(24)
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="studio-server", daemon=True)
        self._thread.start()
        try:
            self.port = asyncio.run_coroutine_threadsafe(self._start(port), self._loop).result(timeout=60)
        except BaseException:
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(timeout=10)
            raise
        shown = "127.0.0.1" if host in _WILDCARDS else (f"[{host}]" if ":" in host else host)
        self.url = f"http://{shown}:{self.port}/?token={self.token}"

    async def _start(self, port: int) -> int:
        # The guard's port is the one bound (port 0 picks a free one): set it once known.
        self.studio = Studio(self.session, Guard(self.token, frozenset(), ""))
        await asyncio.get_running_loop().run_in_executor(self.studio.worker, self.studio.prepare)
        self._runner = web.AppRunner(make_app(self.studio), access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, port)
        try:
            await site.start()
        except OSError as err:
            await self._runner.cleanup()
            raise BadInputError(
                f"--port {port}", f"cannot listen on {self.host}:{port} ({err.strerror or err})"
            ) from err
        bound = int(self._runner.addresses[0][1])
        self.studio.guard = Guard(self.token, allowed_hosts(self.host, bound), f"autosweep_studio_{bound}")
        return bound

    def stop(self) -> None:
        async def _stop() -> None:
            await self._runner.cleanup()

        asyncio.run_coroutine_threadsafe(_stop(), self._loop).result(timeout=30)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=10)
        self.studio.worker.shutdown(wait=True)


def start(session: Session, *, host: str = "127.0.0.1", port: int = 0) -> Running:
    """Serve ``session`` on ``host:port`` (0: a free port) in a background thread."""
    return Running(session, host, port)
