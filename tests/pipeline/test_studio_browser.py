"""`autosweep studio` in a real browser: Debian's chromium and chromium-driver, driven by
selenium (its own driver manager never runs: the driver is /usr/bin/chromedriver).

One walk through the sample mug, as a user would: open the photo (the network finds the
parts), see the parts listed, delete the handle, box an empty patch of floor (one sentence,
the model stays), box the handle (it comes back), give an impossible dimension (one
sentence), change the body's profile radius with `autosweep edit`'s ``size`` operation,
set the body's real height (the edit stays), assign the rim's profile to the handle's mask (the model is
fitted again and the number edit dropped) and undo that, undo and redo, save, read the
saved STEP and parts.json back, and reopen the saved folder. A screenshot is taken at each step; with
``STUDIO_SCREENSHOTS=DIR`` set they are copied there too (the README's pictures come from
``STUDIO_SCREENSHOTS=docs/studio``).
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

    def draw_box(self, box: tuple[int, int, int, int], *, shot: str | None = None) -> None:
        """Press the box tool and drag ``box`` (photo pixels) on the photo; ``shot``: a
        screenshot of the box drawn, before the button is released."""
        from selenium.webdriver.common.action_chains import ActionChains

        self.find("#box-tool").click()
        canvas = self.find("#photo-canvas")
        w, h, width = self.driver.execute_script(
            "const r = arguments[0].getBoundingClientRect(); return [r.width, r.height, arguments[0].width];", canvas
        )
        s = w / width

        def at(x: float, y: float) -> tuple[int, int]:  # selenium's offsets are from the centre
            return round(x * s - w / 2), round(y * s - h / 2)

        x0, y0, x1, y1 = box
        chain = ActionChains(self.driver).move_to_element_with_offset(canvas, *at(x0 + 0.5, y0 + 0.5)).click_and_hold()
        chain.move_to_element_with_offset(canvas, *at((x0 + x1) / 2, (y0 + y1) / 2))
        chain.move_to_element_with_offset(canvas, *at(x1 - 0.5, y1 - 0.5)).perform()
        if shot is not None:
            self.shot(shot)
        ActionChains(self.driver).release().perform()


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
