"""Benchmark: how long a studio correction takes to reach the page, as a ratio too.

    python bench/bench_studio.py [--rounds 3]   # a Markdown table; writes bench/results/studio.json

A studio (:mod:`autosweep_cad.pipeline.studio`) is opened on ``samples/mug.jpg`` with its
true masks (``samples/mug_masks``, so that every round starts from the same masks; the
network runs inside the box), as ``autosweep studio samples/mug.jpg --masks
samples/mug_masks`` opens it, and served on loopback. Each correction is a real request, ``POST /api/op``, followed by the requests
the page then makes to show it in both views (``/api/state``, ``/masks.png``,
``/files/overlay.png``, ``/files/model.glb``); its time is from the request sent to the
last byte of the GLB. The browser's own drawing is not included (three.js parsing a
40 kB GLB and the canvas repaint, a few tens of milliseconds).

The corrections, in the order a user makes them on the sample: erase the handle's bottom
arm with the brush and paint it back, delete the handle, box it back (the network inside the box), make the body mask a cuboid body and back (two class
changes), set the body's radius (a number edit), set the body's height (a dimension),
give the rim's profile to the handle's mask and back (two reassignments), delete the body and draw it again
with 3-Sweep strokes (made from the current model's own camera and body, so they lie on
it), then undo and redo. Every round runs them all; the table gives each one's median.

Page load, on a warm server: ``GET /`` with the token and every request the page makes
before it shows the model (its script, style sheet and the three.js modules it imports,
the state, the photo, the masks, the overlay and the GLB); and, where Debian's chromium
and selenium are installed, the page opened in headless chromium until its 3D view shows
the model (three.js parsing, WebGL in software included).

The reference, as in ``bench/bench_speed.py``: a ResNet-50 forward pass at 512x512 (random
weights, torch's threads) timed in the same process between rounds, so that the figures
carry across machines. The issue's targets are seconds on a 2-core CPU (a correction
<= 1.0 s for a 512-px photo, page load <= 1.5 s); both are shown.
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_speed import reference

PHOTO = ROOT / "samples" / "mug.jpg"
MASKS = ROOT / "samples" / "mug_masks"
AROUND_HANDLE = [295, 235, 372, 352]  # x0, y0, x1, y1: the handle of the sample mug
#: The handle's bottom arm (photo pixels), as the browser test erases and paints it.
BOTTOM_ARM = [[300, 338], [318, 339], [336, 338]]
ARM_LINE = [[302, 336], [320, 338], [340, 335], [352, 330]]
RESULTS = ROOT / "bench" / "results" / "studio.json"
TARGET_CORRECTION_S = 1.0
TARGET_PAGE_S = 1.5


class Client:
    """Requests to a running studio, as the page makes them (token header, own Host)."""

    def __init__(self, running) -> None:
        from autosweep_cad.pipeline.studio.server import TOKEN_HEADER

        self.port, self.headers = running.port, {TOKEN_HEADER: running.token}
        self.token = running.token

    def get(self, path: str) -> bytes:
        return self._ask("GET", path)

    def op(self, doc: dict) -> dict:
        reply = json.loads(self._ask("POST", "/api/op", json.dumps(doc).encode()))
        if reply.get("error"):
            raise RuntimeError(f"{doc['op']}: {reply['error']}")
        return reply

    def _ask(self, method: str, path: str, body: bytes | None = None) -> bytes:
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=600)
        try:
            headers = {**self.headers, "Host": f"127.0.0.1:{self.port}"}
            if body is not None:
                headers["Content-Type"] = "application/json"
            conn.request(method, path, body=body, headers=headers)
            resp = conn.getresponse()
            data = resp.read()
            if resp.status != 200:
                try:
                    why = json.loads(data).get("error")
                except ValueError:
                    why = data[:200]
                raise RuntimeError(f"{method} {path}: {resp.status} {why}")
            return data
        finally:
            conn.close()

    def shown(self, doc: dict) -> float:
        """Seconds from ``doc`` sent to both views' files fetched."""
        t0 = time.perf_counter()
        self.op(doc)
        for path in ("/api/state", "/masks.png", "/files/overlay.png", "/files/model.glb"):
            self.get(path)
        return time.perf_counter() - t0

    def page_load(self) -> float:
        t0 = time.perf_counter()
        page = self.get(f"/?token={self.token}").decode()
        scripts = re.findall(r'(?:src|href)="(/static/[^"]+)"', page)
        for path in scripts:
            self.get(path)
        js = (ROOT / "autosweep_cad/pipeline/studio/static/studio.js").read_text()
        for module in re.findall(r'from "three/addons/([^"]+)"', js):
            self.get(f"/static/vendor/three/addons/{module}")
        if 'from "three"' in js:
            self.get("/static/vendor/three/three.module.js")
        for path in ("/api/state", "/photo.png", "/masks.png", "/files/overlay.png", "/files/model.glb"):
            self.get(path)
        return time.perf_counter() - t0


def browser_load(url: str, times: int) -> list[float] | None:
    """Seconds from opening ``url`` in headless chromium to the page showing the model
    (its 3D view loaded), ``times`` times; None without chromium or selenium (the
    studio's browser test uses the same: Debian's chromium and chromium-driver)."""
    chromium, driver_path = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
        from selenium.webdriver.support.ui import WebDriverWait
    except ImportError:
        return None
    if not (chromium.is_file() and driver_path.is_file()):
        return None
    options = webdriver.ChromeOptions()
    options.binary_location = str(chromium)
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--window-size=1600,1200",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
    ):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(str(driver_path)), options=options)
    ready = (
        "const b = document.body, v = b.dataset.version, g = document.querySelector('#view3d');"
        "return !!v && b.dataset.state === 'ready' && g && g.dataset.loaded === v;"
    )
    try:
        out = []
        for i in range(times + 1):  # the first: the browser's own start and caches
            driver.get("about:blank")
            t0 = time.perf_counter()
            driver.get(url)
            WebDriverWait(driver, 300, poll_frequency=0.02).until(lambda d: d.execute_script(ready))
            if i:
                out.append(time.perf_counter() - t0)
        return out
    finally:
        driver.quit()


def _state(client: Client) -> dict:
    return json.loads(client.get("/api/state"))


def _masks_of(state: dict, part: str) -> list[str]:
    return [m["name"] for m in state["masks"] if m.get("part") == part]


def _strokes_for(client: Client, part: str) -> dict:
    """3-Sweep strokes of ``part`` made from the current model (its camera, its end
    circle and axis), as bench/bench_strokes.py makes them from a true model."""
    from bench_strokes import true_strokes

    from autosweep_cad.graph import load_graph

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "parts.json"
        path.write_bytes(client.get("/files/parts.json"))
        graph = load_graph(path)
    graph = graph.keeping([part])
    s = true_strokes(graph, np.random.default_rng(0), 0.0)
    return {
        "op": "strokes",
        "kind": "cylinder",
        "across": np.asarray(s.across).tolist(),
        "width": [np.asarray(s.width).tolist()],
        "axis": np.asarray(s.axis).tolist(),
    }


def round_of(client: Client) -> dict[str, float]:
    """Every correction once, from the first version; each is undone by a later one where
    the sequence needs it (the caller undoes the rest)."""
    t: dict[str, float] = {}
    state = _state(client)
    (handle_mask,) = _masks_of(state, "handle_0")
    body_masks = _masks_of(state, "body_0")
    body_mask = next(m for m in body_masks if "body" in m)
    rim = next(m for m in body_masks if "profile" in m)
    # The brush on the handle's true mask: its bottom arm erased, then painted back.
    t["brush: erase"] = client.shown(
        {"op": "paint", "mask": handle_mask, "points": BOTTOM_ARM, "radius": 9, "erase": True, "cls": None}
    )
    t["brush: paint"] = client.shown(
        {"op": "paint", "mask": handle_mask, "points": ARM_LINE, "radius": 6, "erase": False, "cls": None}
    )
    t["delete a part"] = client.shown({"op": "delete_part", "part": "handle_0"})
    t["box a missed part"] = client.shown({"op": "box", "box": AROUND_HANDLE, "cls": "cylinder_body"})
    (handle_mask,) = _masks_of(_state(client), "handle_0")
    t["change a mask's class"] = client.shown({"op": "set_class", "mask": body_mask, "cls": "cuboid_body"})
    body_mask = next(m["name"] for m in _state(client)["masks"] if m["cls"] == "cuboid_body")
    client.shown({"op": "set_class", "mask": body_mask, "cls": "cylinder_body"})
    t["number edit (radius)"] = client.shown({"op": "edit", "part": "body_0", "operation": "size", "args": "radius=40"})
    t["real dimension (height)"] = client.shown({"op": "dimension", "part": "body_0", "measure": "height", "mm": 95})
    t["assign a profile"] = client.shown({"op": "assign_profile", "profile": rim, "body": handle_mask})
    client.shown({"op": "assign_profile", "profile": rim, "body": None})
    strokes = _strokes_for(client, "body_0")
    client.shown({"op": "delete_part", "part": "body_0"})
    t["3-Sweep strokes"] = client.shown(strokes)
    t["undo"] = client.shown({"op": "undo"})
    t["redo"] = client.shown({"op": "redo"})
    return t


def _object_box(photo: Path, width: int, height: int) -> list[int]:
    """Where a user would box the object: around the photo's given body masks when it has
    them (``masks/`` beside it, as in ``../shared/dev-real``), else the middle 60%."""
    from recognition.masks import read_masks

    folder = photo.parent / "masks"
    if folder.is_dir():
        union = read_masks(folder, shape=(height, width)).union()
        ys, xs = np.nonzero(union)
        m = 4
        return [
            max(0, int(xs.min()) - m),
            max(0, int(ys.min()) - m),
            min(width, int(xs.max()) + 1 + m),
            min(height, int(ys.max()) + 1 + m),
        ]
    return [round(0.2 * width), round(0.2 * height), round(0.8 * width), round(0.8 * height)]


def walk(photo: Path, tmp: Path) -> dict:
    """The studio's corrections on one photo through its Session, each step's outcome (ok
    and seconds, or the one sentence that refused it): open (the network), delete the
    least confident part and undo, box the object, erase a dab of the largest mask with
    the brush and undo, set the model's height to 100 mm, save, reopen."""
    from autosweep_cad.errors import AutosweepError
    from autosweep_cad.pipeline.studio.corrections import Measure
    from autosweep_cad.pipeline.studio.session import Session
    from recognition.masks import Box

    row: dict = {"photo": str(photo), "steps": {}}

    def step(name: str, do) -> bool:
        t0 = time.perf_counter()
        try:
            do()
        except AutosweepError as err:
            row["steps"][name] = {"ok": False, "said": str(err), "s": round(time.perf_counter() - t0, 2)}
            return False
        row["steps"][name] = {"ok": True, "s": round(time.perf_counter() - t0, 2)}
        return True

    out = tmp / photo.parent.name
    t0 = time.perf_counter()
    try:
        session = Session.open_photo(photo, out)
    except AutosweepError as err:
        row["steps"]["open"] = {"ok": False, "said": str(err), "s": round(time.perf_counter() - t0, 2)}
        return row
    row["steps"]["open"] = {"ok": True, "s": round(time.perf_counter() - t0, 2)}
    try:
        graph = session.current.result.graph
        row["parts"] = len(graph.parts)
        h, w = session.image.shape[:2]
        weakest = min(graph.parts, key=lambda p: p.confidence or 0.0).name
        if step("delete the least confident part", lambda: session.delete_part(weakest)):
            session.undo()
        box = _object_box(photo, w, h)
        step("box the object", lambda: session.add_box(Box.parse(",".join(map(str, box)), where="box")))
        largest = max(session.current.work.masks.instances, key=lambda i: i.area)
        ys, xs = np.nonzero(largest.mask)
        i = len(xs) // 2
        dab = [[float(xs[i]), float(ys[i])]]
        if step("brush: erase a dab", lambda: session.paint(largest.name, dab, 3, erase=True)):
            session.undo()
        step("height 100 mm", lambda: session.set_dimension(None, Measure.HEIGHT, 100.0))
        step("save", session.save)
        row["parts_saved"] = len(session.current.result.graph.parts)
    finally:
        session.close()

    def reopen() -> None:
        again = Session.reopen(out)
        try:
            row["parts_reopened"] = len(again.current.result.graph.parts)
        finally:
            again.close()

    step("reopen", reopen)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument(
        "--walk",
        nargs="+",
        type=Path,
        metavar="PHOTO",
        help="instead: the corrections on each photo through the studio's session (e.g. ../shared/dev-real/*/image.jpg)",
    )
    args = ap.parse_args()
    if args.walk:
        with tempfile.TemporaryDirectory() as tmp:
            rows = [walk(p, Path(tmp)) for p in args.walk]
        for r in rows:
            steps = "; ".join(
                f"{k}: {'ok' if v['ok'] else 'refused (' + v['said'] + ')'} {v['s']:.1f} s"
                for k, v in r["steps"].items()
            )
            print(f"{r['photo']}: {r.get('parts', 0)} parts; {steps}")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        tmp_out = args.out.with_suffix(".json.tmp")
        tmp_out.write_text(
            json.dumps({"command": "python bench/bench_studio.py " + " ".join(sys.argv[1:]), "walks": rows}, indent=1)
            + "\n"
        )
        tmp_out.replace(args.out)
        return

    import torch

    from autosweep_cad.pipeline.studio.server import start
    from autosweep_cad.pipeline.studio.session import Session

    forward = reference()

    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        session = Session.open_photo(PHOTO, Path(tmp) / "out", masks=MASKS)
        opened = time.perf_counter() - t0
        running = start(session)
        try:
            client = Client(running)
            forward(), client.page_load(), round_of(client)  # warm up: imports, caches
            browser = browser_load(running.url, args.rounds)
            refs, loads, rounds = [], [], []
            for _ in range(args.rounds):
                refs.append(forward())
                loads.append(client.page_load())
                rounds.append(round_of(client))
                while session.can_undo:  # back to the first version for the next round
                    session.undo()
                running.studio.prepare()
        finally:
            running.stop()
            session.close()
    ref = statistics.median(refs)
    corrections = {k: statistics.median(r[k] for r in rounds) for k in rounds[0]}
    report = {
        "command": "python bench/bench_studio.py " + " ".join(sys.argv[1:]),
        "photo": str(PHOTO.relative_to(ROOT)),
        "rounds": args.rounds,
        "load_avg": {"start": [round(v, 2) for v in load0], "end": [round(v, 2) for v in os.getloadavg()]},
        "threads": torch.get_num_threads(),
        "open_s": round(opened, 3),
        "reference_s": round(ref, 3),
        "page_load_s": round(statistics.median(loads), 3),
        "browser_load_s": None if browser is None else round(statistics.median(browser), 3),
        "corrections_s": {k: round(v, 3) for k, v in corrections.items()},
    }
    rows = [
        "| measured | seconds | ratio to ResNet-50 | target |",
        "|---|---:|---:|---|",
        f"| ResNet-50 forward, 512², warm (the reference) | {ref:.3f} | 1.00× |  |",
        _row("page load, warm server: its requests", report["page_load_s"], ref, TARGET_PAGE_S),
    ]
    if browser is not None:
        rows.append(
            _row("page load in headless chromium, to the 3D view shown", report["browser_load_s"], ref, TARGET_PAGE_S)
        )
    rows += [_row(k, v, ref, TARGET_CORRECTION_S) for k, v in corrections.items()]
    print("\n".join(rows))
    print(f"\nopened in {opened:.2f} s (first fit, cold); load average {report['load_avg']}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = args.out.with_suffix(".json.tmp")
    tmp_out.write_text(json.dumps(report, indent=1) + "\n")
    tmp_out.replace(args.out)


def _row(what: str, s: float, ref: float, target: float) -> str:
    met = "met" if s <= target else "**not met**"
    return f"| {what} | {s:.3f} | {s / ref:.2f}× | ≤ {target:g} s {met} |"


if __name__ == "__main__":
    main()
