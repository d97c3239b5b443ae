"""`autosweep studio` in a real browser: Debian's chromium and chromium-driver, driven by
selenium (its own driver manager never runs: the driver is /usr/bin/chromedriver).

One walk through the sample mug, as a user would: open the photo (the network finds the
parts), see the parts listed, delete the handle, box an empty patch of floor (one sentence,
the model stays), box the handle (it comes back), give an impossible dimension (one
sentence), change the body's profile radius with `autosweep edit`'s ``size`` operation,
set the body's real height (the edit stays), assign the rim's profile to the handle's mask (the model is
fitted again and the number edit dropped) and undo that, undo and redo, save, read the
saved STEP and parts.json back, and reopen the saved folder. Then the brush on the mug's
true masks: erase the handle's bottom arm (the handle is fitted again, shorter), paint
it back, and a stroke that misses the mask (one sentence). Then 3-Sweep strokes on a
generated mug whose masks miss its body: three clicks and a drag give the body, whose
radius and length are checked against the scene's truth. A screenshot is taken at each
step; with ``STUDIO_SCREENSHOTS=DIR`` set they are copied there too (the README's
pictures come from ``STUDIO_SCREENSHOTS=docs/studio``).
"""

from __future__ import annotations

import os
import queue
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from autosweep_cad.graph import Circle, load_graph
from tests.helpers import ROOT, read_step_parts

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
MUG = ROOT / "samples" / "mug.jpg"
MUG_MASKS = ROOT / "samples" / "mug_masks"
AROUND_HANDLE = (295, 235, 372, 352)  # x0, y0, x1, y1 in photo pixels
FLOOR = (8, 8, 100, 100)  # the checkered floor in the top-left corner: no object
#: Seconds a step may take on a busy 2-core machine (the first one runs the network).
STEP_S = 300


@pytest.fixture
def browser():
    pytest.importorskip("selenium", reason="selenium is not installed (pip install -e '.[test]')")
    if not (CHROMIUM.is_file() and CHROMEDRIVER.is_file()):
        pytest.skip(
            "Debian's chromium and chromium-driver are not installed (apt-get install chromium chromium-driver)"
        )
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for arg in (
        "--headless=new",
        "--no-sandbox",  # as root (CI) chromium runs only without its sandbox
        "--disable-dev-shm-usage",
        "--window-size=1600,1200",
        "--use-angle=swiftshader",  # WebGL in software: the 3D view renders headless
        "--enable-unsafe-swiftshader",
    ):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    yield driver
    driver.quit()


class _Studio:
    """``autosweep studio ARGS --no-browser`` in a child process, and the URL it printed."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "autosweep_cad", "studio", *args, "--no-browser"],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=ROOT,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.output: list[str] = []
        while True:
            try:
                line = self.lines.get(timeout=STEP_S)
            except queue.Empty:
                self.stop()
                pytest.fail(f"the studio printed no URL in {STEP_S} s: {self.output}")
            self.output.append(line)
            if line.startswith("studio: "):
                self.url = line.split(" ", 1)[1].strip()
                return
            if self.proc.poll() is not None and self.lines.empty():
                pytest.fail(f"the studio ended: {self.output}")

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line)
        self.lines.put("")

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=60)


class _Page:
    def __init__(self, driver, shots: Path) -> None:
        from selenium.webdriver.support.ui import WebDriverWait

        self.driver = driver
        self.wait = WebDriverWait(driver, STEP_S, poll_frequency=0.2)
        self.shots = shots
        shots.mkdir(parents=True, exist_ok=True)
        self.copy_to = Path(os.environ["STUDIO_SCREENSHOTS"]) if os.environ.get("STUDIO_SCREENSHOTS") else None

    def find(self, css: str):
        from selenium.webdriver.common.by import By

        return self.driver.find_element(By.CSS_SELECTOR, css)

    def version(self) -> str:
        return self.find("body").get_attribute("data-version") or ""

    def settled(self, old: str | None = None) -> str:
        """Wait until the page shows a version (other than ``old``) with its 3D view loaded."""

        def ready(_):
            v = self.version()
            body = self.find("body")
            return (
                v
                and v != old
                and body.get_attribute("data-state") == "ready"
                and self.find("#view3d").get_attribute("data-loaded") == v
            )

        self.wait.until(ready)
        return self.version()

    def error(self) -> str:
        self.wait.until(lambda _: "error" in (self.find("#message").get_attribute("class") or ""))
        self.wait.until(lambda _: self.find("body").get_attribute("data-state") == "ready")
        return self.find("#message").text

    def parts(self) -> list[str]:
        from selenium.webdriver.common.by import By

        return [r.get_attribute("data-part") for r in self.driver.find_elements(By.CSS_SELECTOR, "#parts tbody tr")]

    def axis_mm(self, part: str) -> float:
        return float(self.find(f'#parts tr[data-part="{part}"] td.length').text)

    def confidence(self, part: str) -> float:
        return float(self.find(f'#parts tr[data-part="{part}"] td.conf').text)

    def profile_mm(self, part: str) -> str:
        return self.find(f'#parts tr[data-part="{part}"] td:nth-child(6)').text

    def masks_of(self, part: str) -> list[str]:
        from selenium.webdriver.common.by import By

        rows = self.driver.find_elements(By.CSS_SELECTOR, "#masks tbody tr")
        return [r.get_attribute("data-mask") for r in rows if r.find_element(By.CSS_SELECTOR, "td.part").text == part]

    def shot(self, name: str) -> None:
        path = self.shots / f"{name}.png"
        self.driver.execute_script("window.scrollTo(0, 0);")  # the message, the photo and the lists
        self.driver.save_screenshot(str(path))
        if self.copy_to is not None:  # for the README: 256 colours, a third of the bytes
            from PIL import Image

            self.copy_to.mkdir(parents=True, exist_ok=True)
            with Image.open(path) as im:
                small = im.convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
            small.save(self.copy_to / path.name, optimize=True)

    def _on_photo(self):
        """The photo's canvas, and photo pixels -> selenium's offsets (from its centre)."""
        canvas = self.find("#photo-canvas")
        w, h, width = self.driver.execute_script(
            "const r = arguments[0].getBoundingClientRect(); return [r.width, r.height, arguments[0].width];", canvas
        )
        s = w / width

        def at(x: float, y: float) -> tuple[int, int]:
            return round(x * s - w / 2), round(y * s - h / 2)

        return canvas, at

    def drag(self, points, *, shot: str | None = None) -> None:
        """Press on the photo at ``points[0]`` (photo pixels), move through the others and
        release; ``shot``: a screenshot before the button is released."""
        from selenium.webdriver.common.action_chains import ActionChains

        canvas, at = self._on_photo()
        chain = ActionChains(self.driver).move_to_element_with_offset(canvas, *at(*points[0])).click_and_hold()
        for p in points[1:]:
            chain.move_to_element_with_offset(canvas, *at(*p))
        chain.perform()
        if shot is not None:
            self.shot(shot)
        ActionChains(self.driver).release().perform()

    def click_photo(self, point) -> None:
        from selenium.webdriver.common.action_chains import ActionChains

        canvas, at = self._on_photo()
        ActionChains(self.driver).move_to_element_with_offset(canvas, *at(*point)).click().perform()

    def draw_box(self, box: tuple[int, int, int, int], *, shot: str | None = None) -> None:
        """Press the box tool and drag ``box`` (photo pixels) on the photo; ``shot``: a
        screenshot of the box drawn, before the button is released."""
        self.find("#box-tool").click()
        x0, y0, x1, y1 = box
        self.drag([(x0 + 0.5, y0 + 0.5), ((x0 + x1) / 2, (y0 + y1) / 2), (x1 - 0.5, y1 - 0.5)], shot=shot)

    def mask_pixels(self, mask: str) -> int:
        return int(self.find(f'#masks tr[data-mask="{mask}"] td:nth-child(5)').text)

    def message(self) -> str:
        return self.find("#message").text

    def fetch_text(self, path: str) -> str:
        return self.driver.execute_async_script(
            "fetch(arguments[0]).then(r => r.text()).then(arguments[1], e => arguments[1](String(e)));", path
        )


def _height(shape) -> float:
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib

    box = Bnd_Box()
    BRepBndLib.AddOptimal_s(shape, box, False, False)
    _, _, z0, _, _, z1 = box.Get()
    return z1 - z0


def test_a_user_corrects_the_mug_and_saves_it(browser, tmp_path):
    from selenium.webdriver.support.ui import Select

    out = tmp_path / "mug"
    studio = _Studio(str(MUG), "-o", str(out))
    page = _Page(browser, tmp_path / "shots")
    try:
        browser.get(studio.url)
        v = page.settled()
        assert page.parts() == ["body_0", "handle_0"]
        assert browser.current_url.endswith("/")  # the token left the address bar
        handle_confidence = page.confidence("handle_0")
        page.shot("1-opened")

        page.find('button[data-delete-part="handle_0"]').click()
        v = page.settled(v)
        assert page.parts() == ["body_0"]
        page.shot("2-handle-deleted")

        page.draw_box(FLOOR)
        assert "no object" in page.error() and page.version() == v and page.parts() == ["body_0"]
        page.shot("3-empty-box-refused")

        page.draw_box(AROUND_HANDLE, shot="4-box-around-the-handle")
        v = page.settled(v)
        assert page.parts() == ["body_0", "handle_0"]
        # The network saw a sliver of the handle (its part has confidence 0.00); the box finds
        # the whole handle, and the part fitted to it explains its mask.
        assert page.confidence("handle_0") >= max(0.5, handle_confidence)
        assert page.axis_mm("handle_0") > 60.0
        page.shot("5-handle-found")

        # A number edit, as `autosweep edit --op size:body_0:radius=40` makes it.
        Select(page.find("#edit-part")).select_by_value("body_0")
        Select(page.find("#edit-op")).select_by_value("size")
        page.find("#edit-args").send_keys("radius=x")
        page.find("#edit-apply").click()
        assert page.error() == "--op size:body_0:radius=x: must be a number (got 'x')." and page.version() == v
        page.find("#edit-args").clear()
        page.find("#edit-args").send_keys("radius=40")
        page.find("#edit-apply").click()
        v = page.settled(v)
        assert page.profile_mm("body_0") == "⌀ 80.0"
        assert "--op size:body_0:radius=40" in page.find("#edit-list").text
        page.shot("6-radius-set")
        radius_set = v

        # A real dimension rescales the model under the number edit, which stays.
        Select(page.find("#dim-part")).select_by_value("body_0")
        Select(page.find("#dim-measure")).select_by_value("height")
        page.find("#dim-mm").send_keys("0")
        page.find("#dim-apply").click()
        assert "greater than 0" in page.error() and page.version() == v
        page.find("#dim-mm").clear()
        page.find("#dim-mm").send_keys("95")
        page.find("#dim-apply").click()
        v = page.settled(v)
        assert page.find('#parts tr[data-part="body_0"] td.size').text.endswith("× 95.0")
        assert page.profile_mm("body_0") == "⌀ 80.0"
        page.shot("7-height-set")

        # The rim's profile given to the handle's mask: fitted again, the number edit dropped.
        profile = page.find("select[data-profile]")
        rim = profile.get_attribute("data-profile")
        (handle_mask,) = page.masks_of("handle_0")
        Select(profile).select_by_value(handle_mask)
        assigned = page.settled(v)
        assert "number edit was dropped" in page.find("#message").text
        assert Select(page.find(f'select[data-profile="{rim}"]')).first_selected_option.text == handle_mask
        assert page.profile_mm("body_0") != "⌀ 80.0"
        page.shot("8-profile-assigned")
        page.find("#undo").click()
        assert page.settled(assigned) == v and page.profile_mm("body_0") == "⌀ 80.0"

        page.find("#undo").click()
        assert page.settled(v) == radius_set
        page.find("#redo").click()
        assert page.settled() == v

        page.find("#save").click()
        page.wait.until(lambda _: page.find("#message").text.startswith("Saved to"))
        page.shot("9-saved")
        status = browser.execute_async_script(
            "fetch(document.querySelector('a[data-file=\"model.step\"]').href).then(r => arguments[0](r.status));"
        )
        assert status == 200
        # Nothing went wrong in the page itself (a refused request is the network's entry).
        logs = browser.get_log("browser")
        assert [e["message"] for e in logs if e["level"] == "SEVERE" and e.get("source") != "network"] == []
    finally:
        studio.stop()

    parts = read_step_parts(out / "model.step")
    assert set(parts) == {"body_0", "handle_0"}
    assert _height(parts["body_0"]) == pytest.approx(95.0, rel=0.01)
    assert load_graph(out / "parts.json").part("body_0").profile == Circle(40.0)

    again = _Studio(str(out))
    try:
        browser.get(again.url)
        page.settled()
        assert page.parts() == ["body_0", "handle_0"]
        assert page.find('#parts tr[data-part="body_0"] td.size').text.endswith("× 95.0")
        assert page.profile_mm("body_0") == "⌀ 80.0"  # the number edit, applied again
        page.shot("10-reopened")
    finally:
        again.stop()


#: The handle of the mug's true masks (cylinder_body_0, x 298..364, y 243..347) is a C: a
#: stroke along its bottom arm with a radius that takes the whole arm, and the arm's
#: middle line with about half its thickness, which paints it back.
HANDLE_MASK = "cylinder_body_0"
BOTTOM_ARM = [(300.0, 338.0), (318.0, 339.0), (336.0, 338.0)]
ARM_LINE = [(302.0, 336.0), (320.0, 338.0), (340.0, 335.0), (352.0, 330.0)]


def _brush(page: _Page, mask: str, radius: int, *, erase: bool) -> None:
    """Choose the brush's mask, radius and paint or erase."""
    from selenium.webdriver.support.ui import Select

    field = page.find("#brush-radius")
    field.clear()
    field.send_keys(str(radius))
    Select(page.find("#brush-mask")).select_by_value(mask)
    if page.find("#brush-erase").is_selected() != erase:
        page.find("#brush-erase").click()


def test_a_user_erases_and_paints_a_mask_with_the_brush(browser, tmp_path):
    studio = _Studio(str(MUG), "--masks", str(MUG_MASKS), "-o", str(tmp_path / "mug"))
    page = _Page(browser, tmp_path / "shots")
    try:
        browser.get(studio.url)
        first = page.settled()
        assert page.parts() == ["body_0", "handle_0"]
        whole = page.axis_mm("handle_0")
        _brush(page, HANDLE_MASK, 9, erase=True)
        page.find("#brush-tool").click()
        assert page.find("#brush-tool").get_attribute("aria-pressed") == "true"
        assert page.message() == f"Drag on the photo to erase from {HANDLE_MASK} (radius 9 px); Brush again ends it."
        page.drag(BOTTOM_ARM, shot="11-brush-erasing")
        v = page.settled(first)
        assert page.message() == f"Erased part of {HANDLE_MASK} (brush radius 9 px); the model has 2 parts now."
        # The handle fitted again to what is left of its mask: shorter by the bottom arm
        # (93 -> 81 mm; its plane, chosen from the arc, turns towards the facing one as
        # the arc loses an arm), and as trusted (the part explains the mask it is fitted to).
        assert page.parts() == ["body_0", "handle_0"] and page.axis_mm("handle_0") < 0.9 * whole
        assert page.mask_pixels(HANDLE_MASK) < 2400  # of its 2823
        assert page.confidence("handle_0") >= 0.9
        page.shot("12-handle-arm-erased")

        # A stroke on the floor misses the mask: one sentence, the model stays.
        page.drag([(40.0, 40.0), (60.0, 50.0), (80.0, 60.0)])
        assert page.error() == f"brush: erasing changes nothing in mask {HANDLE_MASK} (the stroke misses it)."
        assert page.version() == v

        _brush(page, HANDLE_MASK, 6, erase=False)
        page.drag(ARM_LINE, shot="13-brush-painting")
        v = page.settled(v)
        assert page.message() == f"Painted {HANDLE_MASK} (brush radius 6 px); the model has 2 parts now."
        assert page.axis_mm("handle_0") == pytest.approx(whole, rel=0.1)
        # Trusted again, far above the flag (LOW_CONFIDENCE, 0.5): 0.89 since the body's
        # sections are measured across the handle (0.9 or more before).
        assert 2500 < page.mask_pixels(HANDLE_MASK) < 3000 and page.confidence("handle_0") >= 0.85
        page.shot("14-handle-arm-painted-back")

        page.find("#undo").click()
        v = page.settled(v)
        page.find("#undo").click()
        assert page.settled(v) == first and page.axis_mm("handle_0") == whole
        logs = browser.get_log("browser")
        assert [e["message"] for e in logs if e["level"] == "SEVERE" and e.get("source") != "network"] == []
    finally:
        studio.stop()


#: A generated mug (512 px, no clutter; its handle the smaller body mask), opened with
#: only its handle's mask: the body is the missed part that the strokes give.
STROKED_SEED = 3
#: The stroked body's radius and length within this share of the truth, each over the
#: distance from the camera to the visible end's centre, as bench/bench_strokes.py
#: scores them (on this scene they are within 0.5 %; the bench's cans within 1.5 %).
STROKED_SHARE = 0.05


def _with_focal(photo: Path, out: Path, fx: float) -> Path:
    """``photo`` as a PNG (the same pixels) whose EXIF says its focal length, ``fx`` px,
    as a phone writes it (the 35 mm equivalent, whole mm): the modeling stage reads it,
    as it would a phone photo's, instead of guessing it from the masks."""
    import math

    from PIL import Image

    from recognition.masks import FILM_DIAGONAL_MM

    with Image.open(photo) as im:
        exif = Image.Exif()
        exif[0x8769] = {41989: round(fx * FILM_DIAGONAL_MM / math.hypot(*im.size))}  # FocalLengthIn35mmFilm
        im.save(out, exif=exif)
    return out


def _scale_free(graph, part) -> dict[str, float]:
    """A straight part's radius and length over the distance from the camera to its
    visible end's centre (bench/bench_strokes.py's ``measures``, for any part)."""
    import numpy as np

    from autosweep_cad.graph.camera import world_to_camera
    from tests.modeling.test_strokes import BENCH

    top, bottom, _, _ = BENCH._frame(part)
    depth = float(np.linalg.norm(world_to_camera(top[None], graph.camera.world_from_camera)[0]))
    scale = BENCH._end_scales(part)[0]
    return {"radius": part.profile.radius * scale / depth, "length": float(np.linalg.norm(top - bottom)) / depth}


def test_a_user_gives_a_missed_part_by_its_3_sweep_strokes(browser, tmp_path):
    import shutil

    import numpy as np

    from autosweep_cad.graph import PartGraph
    from recognition.masks import read_masks
    from recognition.synth.engine import SynthConfig, write_scene
    from tests.modeling.test_strokes import BENCH

    write_scene(SynthConfig(count=1, seed=STROKED_SEED, size=512, families=("mug",), clutter=False), 0, tmp_path)
    scene = tmp_path / "scene_000000"
    truth = load_graph(scene / "parts.json")
    body = truth.parts[0]
    assert body.parent is None and isinstance(body.profile, Circle) and body.trajectory.curve.value == "line"
    handle = min(read_masks(scene / "masks").bodies, key=lambda i: i.area)
    given = tmp_path / "given"
    given.mkdir()
    shutil.copyfile(scene / "masks" / f"{handle.name}.png", given / f"{handle.name}.png")
    # The strokes a hand makes on the true body (the bench's, without noise): the ends of
    # its top's widest diameter, a point on the rim off it, and the axis to the far end.
    strokes = BENCH.true_strokes(truth, np.random.default_rng(0), 0.0)
    across, width, axis = (np.asarray(v, dtype=float) for v in (strokes.across, strokes.width, strokes.axis))

    photo = _with_focal(scene / "image.jpg", tmp_path / "mug.png", truth.camera.fx)
    studio = _Studio(str(photo), "--masks", str(given), "-o", str(tmp_path / "out"))
    page = _Page(browser, tmp_path / "shots")
    try:
        browser.get(studio.url)
        v = page.settled()
        assert page.parts() == ["body_0"]  # the handle's mask alone: a part of its own
        assert "(EXIF)" in page.find("#footer").text
        page.find("#sweep-tool").click()
        assert page.message().startswith("Click one end of the part's end")
        page.click_photo(across[0])
        page.click_photo(across[1])
        assert page.message().startswith("Click a point on the end's rim")
        page.click_photo(width)
        assert page.message().startswith("Drag from the end's centre")
        path = [axis[0] + t * (axis[1] - axis[0]) for t in np.linspace(0.0, 1.0, 6)]
        page.drag(path, shot="15-strokes-drawn")
        v = page.settled(v)
        said = page.message()
        assert said.startswith("The strokes gave cylinder_body_") and said.endswith("the model has 2 parts now.")
        new_mask = said.split()[3].rstrip(",")
        (part,) = [p for p in page.parts() if new_mask in page.masks_of(p)]
        page.shot("16-stroked-part")

        # The part against the truth, from the version's own parts.json.
        graph = PartGraph.from_json(page.fetch_text(f"/files/parts.json?v={v}"))
        got = graph.part(part)
        assert got.kind is body.kind and got.trajectory.curve.value == "line" and isinstance(got.profile, Circle)
        assert page.profile_mm(part) == f"⌀ {2 * got.profile.radius:.1f}"
        want, have = _scale_free(truth, body), _scale_free(graph, got)
        for key in ("radius", "length"):
            assert have[key] == pytest.approx(want[key], rel=STROKED_SHARE), key
    finally:
        studio.stop()
