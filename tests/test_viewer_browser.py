"""The HTML viewer in headless Chromium: it draws, every grasp is drawn, a click on the list
highlights that grasp. Needs ``selenium`` (pip) and Debian's ``chromium`` and
``chromium-driver`` (apt); skipped when they are missing. Nothing is downloaded at run time.

The last screenshot is kept in tests/artifacts/viewer.png for a human to look at.
"""

import shutil
import time
from pathlib import Path

import pytest

import normalgrasp
from normalgrasp import scenes
from normalgrasp.io import make_cloud, write_json
from normalgrasp.viz import load_grasps_json, render, scene_from_dict, write_html

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install selenium)")

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
ARTIFACTS = Path(__file__).resolve().parent / "artifacts"
CHROME_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=1280,800")

pytestmark = pytest.mark.skipif(CHROMIUM is None or CHROMEDRIVER is None,
                                reason="needs chromium and chromedriver (apt-get install chromium chromium-driver)")


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """Viewer pages of a box on a table: (page from grasps.json and the cloud, its grasps, page
    written by ``render`` with the rejected candidates, their number)."""
    points, normals = scenes.box_on_table(spacing=0.003)
    cloud = make_cloud(points - [0.5, 0.0, 0.6], normals)
    result = normalgrasp.detect(cloud)
    assert len(result) > 1, result.reason
    folder = tmp_path_factory.mktemp("browser")
    write_json(result, folder / "grasps.json")
    data = load_grasps_json(folder / "grasps.json")
    path = folder / "view.html"
    write_html(scene_from_dict(data, cloud), path)
    render(result, cloud, html=folder / "with_rejected.html")
    return path, data["grasps"], folder / "with_rejected.html", len(result.rejected["scores"])


@pytest.fixture(scope="module")
def browser():
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in CHROME_FLAGS:
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    yield driver
    driver.quit()


def viewer(driver) -> dict:
    return driver.execute_script("return window.normalgraspViewer && {ready: window.normalgraspViewer.ready, "
                                 "grippersDrawn: window.normalgraspViewer.grippersDrawn, "
                                 "pointsDrawn: window.normalgraspViewer.pointsDrawn, "
                                 "highlighted: window.normalgraspViewer.highlighted, "
                                 "frames: window.normalgraspViewer.frames}")


def wait_for(driver, condition, timeout=10.0) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        state = viewer(driver)
        if state and condition(state):
            return state
        time.sleep(0.05)
    raise AssertionError(f"viewer state never met the condition: {viewer(driver)}")


def test_viewer_draws_every_grasp_and_highlights_on_click(browser, page):
    from selenium.webdriver.common.by import By

    path, grasps, _, _ = page
    browser.get(path.as_uri())
    state = wait_for(browser, lambda s: s["ready"])
    assert state["grippersDrawn"] == len(grasps)
    assert state["pointsDrawn"] > 1000
    assert state["highlighted"] is None

    drawn = browser.execute_script(
        "var c = document.getElementById('ng-canvas'), d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data,"
        " n = 0; for (var i = 0; i < d.length; i += 4) if (d[i] !== d[0] || d[i + 1] !== d[1] || d[i + 2] !== d[2]) n++;"
        " return n / (d.length / 4);")
    assert drawn > 0.2  # a fifth of the canvas differs from the background

    entries = browser.find_elements(By.CSS_SELECTOR, "li.ng-grasp")
    assert [int(e.get_attribute("data-rank")) for e in entries] == [g["rank"] for g in grasps]
    frames = state["frames"]
    entries[1].click()
    state = wait_for(browser, lambda s: s["frames"] > frames)
    assert state["highlighted"] == grasps[1]["rank"]
    assert state["grippersDrawn"] == len(grasps)
    assert "ng-on" in entries[1].get_attribute("class")
    entries[1].click()
    assert wait_for(browser, lambda s: s["highlighted"] is None)["highlighted"] is None
    entries[0].click()
    wait_for(browser, lambda s: s["highlighted"] == grasps[0]["rank"])

    ARTIFACTS.mkdir(exist_ok=True)
    shot = ARTIFACTS / "viewer.png"
    browser.save_screenshot(str(shot))
    from matplotlib.image import imread

    image = imread(shot)[..., :3]
    assert image.std() > 0.05
    green = (image[..., 1] > image[..., 0] + 0.2) & (image[..., 1] > image[..., 2] + 0.2)
    assert green.mean() > 0.005  # green-band grippers on the canvas


def test_viewer_shows_rejected_candidates_on_request(browser, page):
    from selenium.webdriver.common.by import By

    _, _, path, n_rejected = page
    assert n_rejected > 0
    browser.get(path.as_uri())
    wait_for(browser, lambda s: s["ready"])
    assert browser.execute_script("return window.normalgraspViewer.rejectedDrawn") == 0
    assert not browser.find_element(By.ID, "ng-rejected-box").is_displayed()
    frames = viewer(browser)["frames"]
    browser.find_element(By.ID, "ng-toggle-rejected").click()
    wait_for(browser, lambda s: s["frames"] > frames)
    assert browser.execute_script("return window.normalgraspViewer.rejectedDrawn") > 0
    reasons = {e.get_attribute("data-reason") for e in browser.find_elements(By.CSS_SELECTOR, "li.ng-reject")}
    assert reasons <= {"below table plane", "hand hits points", "palm in occluded space"} and reasons


def test_viewer_shows_the_checked_volume_on_request(browser, page):
    path, grasps, _, _ = page
    browser.get(path.as_uri())
    wait_for(browser, lambda s: s["ready"])
    assert browser.execute_script("return window.normalgraspViewer.checkedDrawn") == 0
    frames = viewer(browser)["frames"]
    browser.find_element("id", "ng-toggle-checked").click()
    wait_for(browser, lambda s: s["frames"] > frames)
    assert browser.execute_script("return window.normalgraspViewer.checkedDrawn") == len(grasps)
    frames = viewer(browser)["frames"]
    browser.execute_script("window.normalgraspViewer.highlight(1)")
    wait_for(browser, lambda s: s["highlighted"] == 1 and s["frames"] > frames)
    assert browser.execute_script("return window.normalgraspViewer.checkedDrawn") == 1  # the highlighted grasp's only
