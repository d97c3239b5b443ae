"""The studio's server without a browser, over raw HTTP on loopback: it answers only
its own Host, only with its token (and a change only with the token in a header),
refuses large bodies, serves only the files it knows, and answers a bad request with
one sentence while the model stays."""

from __future__ import annotations

import http.client
import json

import pytest

from autosweep_cad.errors import BadInputError
from autosweep_cad.pipeline.studio.server import MAX_BODY, TOKEN_HEADER, allowed_hosts, start


@pytest.fixture(scope="module")
def server(mug_studio):
    running = start(mug_studio)
    yield running
    running.stop()


def _ask(server, method, path, *, host=None, body=None, headers=None, chunked=False):
    """One request on a fresh connection; (status, headers, body). ``host`` replaces the
    Host header (http.client would send 127.0.0.1:PORT)."""
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
    try:
        conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
        conn.putheader("Host", host if host is not None else f"127.0.0.1:{server.port}")
        for k, v in (headers or {}).items():
            conn.putheader(k, v)
        if chunked:
            conn.putheader("Transfer-Encoding", "chunked")
            conn.endheaders()
            for start_at in range(0, len(body), 65536):
                piece = body[start_at : start_at + 65536]
                conn.send(f"{len(piece):x}\r\n".encode() + piece + b"\r\n")
            conn.send(b"0\r\n\r\n")
        elif body is not None:
            conn.putheader("Content-Length", str(len(body)))
            conn.endheaders()
            conn.send(body)
        else:
            conn.endheaders()
        resp = conn.getresponse()
        return resp.status, dict(resp.getheaders()), resp.read()
    finally:
        conn.close()


def _token(server) -> dict[str, str]:
    return {TOKEN_HEADER: server.token}


def test_the_page_opens_with_its_token_and_sets_a_strict_cookie(server):
    status, headers, body = _ask(server, "GET", f"/?token={server.token}")
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    assert f'content="{server.token}"' in body.decode()
    cookie = headers["Set-Cookie"]
    assert f"autosweep_studio_{server.port}={server.token}" in cookie
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    assert "default-src 'none'" in headers["Content-Security-Policy"]
    status, _, body = _ask(
        server, "GET", "/api/state", headers={"Cookie": f"autosweep_studio_{server.port}={server.token}"}
    )
    assert status == 200 and [p["name"] for p in json.loads(body)["parts"]] == ["body_0", "handle_0"]


@pytest.mark.parametrize(
    "host", ["evil.example", "evil.example:{port}", "127.0.0.1:1", "127.0.0.1", "localhost.evil.example:{port}", ""]
)
def test_a_host_header_not_its_own_is_refused(server, host):
    status, _, body = _ask(server, "GET", f"/?token={server.token}", host=host.format(port=server.port))
    assert status == 403 and b"is not this studio's address" in body
    status, _, _ = _ask(server, "GET", "/api/state", host=host.format(port=server.port), headers=_token(server))
    assert status == 403


@pytest.mark.parametrize("host", ["127.0.0.1:{port}", "localhost:{port}", "LOCALHOST:{port}"])
def test_its_own_names_are_answered(server, host):
    status, _, _ = _ask(server, "GET", "/api/state", host=host.format(port=server.port), headers=_token(server))
    assert status == 200


@pytest.mark.parametrize(
    "path", ["/", "/api/state", "/photo.png", "/masks.png", "/files/model.step", "/static/studio.js"]
)
def test_a_missing_or_wrong_token_is_refused(server, path):
    assert _ask(server, "GET", path)[0] == 403
    assert _ask(server, "GET", path + "?token=wrong")[0] == 403
    assert _ask(server, "GET", path, headers={TOKEN_HEADER: server.token[:-1]})[0] == 403
    assert _ask(server, "GET", path, headers={"Cookie": f"autosweep_studio_{server.port}=wrong"})[0] == 403
    assert _ask(server, "GET", path, headers=_token(server))[0] == 200


def test_a_change_needs_the_token_in_its_header(server):
    body = json.dumps({"op": "undo"}).encode()
    cookie = {"Cookie": f"autosweep_studio_{server.port}={server.token}", "Content-Type": "application/json"}
    status, _, text = _ask(server, "POST", "/api/op", body=body, headers=cookie)
    assert status == 403 and TOKEN_HEADER.encode() in text
    status, _, _ = _ask(server, "POST", f"/api/op?token={server.token}", body=body)
    assert status == 403


@pytest.mark.parametrize("chunked", [False, True])
def test_an_oversized_body_is_refused(server, mug_studio, chunked):
    before = mug_studio.current
    body = b'{"op": "undo", "pad": "' + b"x" * MAX_BODY + b'"}'
    status, _, _ = _ask(server, "POST", "/api/op", body=body, headers=_token(server), chunked=chunked)
    assert status == 413
    assert mug_studio.current is before


@pytest.mark.parametrize(
    "path",
    [
        "/static/../../pyproject.toml",
        "/static/%2e%2e/%2e%2e/%2e%2e/pyproject.toml",
        "/static/..%2f..%2f..%2fcli.py",
        "/static/vendor/../session.py",
        "/static//etc/passwd",
        "/static/index.html",
        "/files/..%2fparts.json",
        "/files/../../../../etc/passwd",
        "/files/studio.json",
        "/files/masks%2fcylinder_body_0.png",
        "/files/%2e%2e%2f%2e%2e%2fpyproject.toml",
        "/../../../etc/passwd",
    ],
)
def test_paths_outside_what_it_serves_are_refused(server, path):
    status, _, body = _ask(server, "GET", path, headers=_token(server))
    assert status in (400, 403, 404)
    assert b"[project]" not in body and b"root:" not in body and b"def " not in body


def test_the_files_are_the_current_versions(server, mug_studio):
    status, headers, body = _ask(server, "GET", "/files/model.step?download=1", headers=_token(server))
    assert status == 200 and body == (mug_studio.current.folder / "model.step").read_bytes()
    assert headers["Content-Disposition"] == 'attachment; filename="mug_model.step"'
    status, headers, body = _ask(server, "GET", "/static/vendor/three/three.module.js", headers=_token(server))
    assert status == 200 and headers["Content-Type"].startswith("text/javascript") and b"three.core.js" in body


def test_only_the_static_files_may_be_kept_and_a_kept_one_is_not_sent_again(server):
    path = "/static/vendor/three/three.core.js"
    status, headers, body = _ask(server, "GET", path, headers=_token(server))
    assert status == 200 and headers["Cache-Control"] == "no-cache" and len(body) > 10**6
    tag = headers["Etag"]
    status, headers, body = _ask(server, "GET", path, headers={**_token(server), "If-None-Match": f'"x", {tag}'})
    assert status == 304 and body == b"" and headers["Etag"] == tag
    status, _, body = _ask(server, "GET", path, headers={**_token(server), "If-None-Match": '"other"'})
    assert status == 200 and len(body) > 10**6
    assert _ask(server, "GET", path, headers={"If-None-Match": tag})[0] == 403  # the token still needed
    for other in ("/", "/api/state", "/photo.png", "/masks.png", "/files/model.glb"):
        assert _ask(server, "GET", other, headers=_token(server))[1]["Cache-Control"] == "no-store", other


@pytest.mark.parametrize(
    ("request_body", "error"),
    [
        (b"not json", "The request is not JSON."),
        (b'{"op": "fly"}', "op fly: is not one of delete_part"),
        (b"[1, 2]", "request: must be a JSON object with an op."),
        (
            b'{"op": "dimension", "part": "body_0", "measure": "height", "mm": 0}',
            "must be a length in mm greater than 0",
        ),
        (
            b'{"op": "dimension", "part": "body_0", "measure": "height", "mm": null}',
            "must be a length in mm greater than 0",
        ),
        (b'{"op": "box", "box": [10, 10, "a", 40]}', "box: must be four whole pixel numbers"),
        (b'{"op": "box", "box": [100, 100, 50, 200]}', "inverted"),
        (b'{"op": "delete_part", "part": "wing_9"}', "part wing_9: no such part in this version."),
        (b'{"op": "set_class", "mask": "cylinder_body_0", "cls": "wheel"}', "set_class: class must be one of"),
        (b'{"op": "undo"}', "undo: nothing to undo."),
        (
            b'{"op": "edit", "part": "body_0", "operation": "scale", "args": "x"}',
            "scale body_0: the factor must be a number > 0 (got 'x').",
        ),
        (b'{"op": "edit", "part": "body_0", "operation": "add", "args": "/etc/passwd"}', "edit: operation must be one"),
        (b'{"op": "edit", "part": "body_0", "operation": "scale", "args": 2}', "its arguments must be text"),
        (
            b'{"op": "assign_profile", "profile": "cylinder_body_0", "body": "cylinder_body_1"}',
            "mask cylinder_body_0: is a body mask: choose a profile to assign to a body.",
        ),
    ],
)
def test_a_bad_request_is_one_sentence_and_the_model_stays(server, mug_studio, request_body, error):
    while mug_studio.can_undo:  # at the first version: nothing to undo
        mug_studio.undo()
    before = mug_studio.current
    status, headers, body = _ask(server, "POST", "/api/op", body=request_body, headers=_token(server))
    assert status == 400 and headers["Content-Type"].startswith("application/json")
    state = json.loads(body)
    assert error in state["error"] and "\n" not in state["error"]
    assert state["version"] == before.number and mug_studio.current is before


def test_an_edit_from_the_page_changes_the_parts_numbers_and_undoes(server, mug_studio):
    while mug_studio.can_undo:
        mug_studio.undo()
    before = mug_studio.current
    op = {"op": "edit", "part": "body_0", "operation": "size", "args": "radius=40"}
    status, _, body = _ask(server, "POST", "/api/op", body=json.dumps(op).encode(), headers=_token(server))
    state = json.loads(body)
    assert status == 200 and state["error"] is None
    assert state["message"] == "Applied --op size:body_0:radius=40; the model has 1 number edit now."
    assert state["edits"] == ["--op size:body_0:radius=40"] and state["version"] == mug_studio.current.number
    assert next(p for p in state["parts"] if p["name"] == "body_0")["profile_mm"] == "⌀ 80.0"
    assert {o["name"] for o in state["edit_operations"]} >= {"scale", "size", "set"}
    status, _, body = _ask(server, "POST", "/api/op", body=b'{"op": "undo"}', headers=_token(server))
    assert status == 200 and json.loads(body)["edits"] == [] and mug_studio.current is before


def test_the_vendored_three_js_is_what_its_record_says():
    # static/vendor/three/README.md lists each file with its sha256: the record holds.
    import hashlib
    import re

    from autosweep_cad.pipeline.studio.server import STATIC

    folder = STATIC / "vendor" / "three"
    rows = re.findall(r"^\| `([^`]+)`[^|]*\| `[^`]+` \| `([0-9a-f]{64})` \|$", (folder / "README.md").read_text(), re.M)
    assert len(rows) == 7
    for name, digest in rows:
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest, name
    assert {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()} == {n for n, _ in rows} | {
        "README.md"
    }
    assert "0.187.0" in (folder / "README.md").read_text() and "MIT" in (folder / "LICENSE").read_text()


def test_a_port_in_use_is_refused_in_one_line(server, mug_studio):
    with pytest.raises(BadInputError, match=rf"^--port {server.port}: cannot listen on 127\.0\.0\.1:{server.port} "):
        start(mug_studio, port=server.port)


def test_the_host_names_answered_are_loopback_and_the_one_given():
    assert allowed_hosts("127.0.0.1", 8000) == {"127.0.0.1:8000", "localhost:8000", "[::1]:8000"}
    assert allowed_hosts("192.0.2.7", 8000) == {"192.0.2.7:8000", "127.0.0.1:8000", "localhost:8000", "[::1]:8000"}
    assert "[2001:db8::1]:8000" in allowed_hosts("2001:db8::1", 8000)


def test_the_page_is_served_after_undoing_to_the_oldest_version_kept(tmp_path, monkeypatch):
    """The server keeps the page's view of every version the session holds: undone to
    the oldest one kept (after older ones were dropped), the page still reads it."""
    from autosweep_cad.pipeline.studio import session as session_module
    from autosweep_cad.pipeline.studio.server import Guard, Studio
    from autosweep_cad.pipeline.studio.session import Session
    from tests.helpers import ROOT

    monkeypatch.setattr(session_module, "HISTORY", 3)
    studio = Session.open_photo(ROOT / "samples" / "mug.jpg", tmp_path / "out", masks=ROOT / "samples" / "mug_masks")
    served = Studio(studio, Guard("t", frozenset(), "c"))
    try:
        served.prepare()
        for mm in (90, 95, 100, 105):  # a dimension: no fit, the cheapest correction
            served.act({"op": "dimension", "part": "", "measure": "height", "mm": mm})
        assert len(studio.numbers) == 3
        while studio.can_undo:
            studio.undo()
        served.prepare()
        assert served.state()["version"] == studio.numbers[0]
        assert served.tint()
        assert set(served._views) <= set(studio.numbers)
    finally:
        served.worker.shutdown(wait=True)
        studio.close()
