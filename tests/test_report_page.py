"""``DIR/report.html`` for runs and sweeps: content from the files, escaping, missing parts as
notes, and the real pages opened in headless Chromium (screenshot, links, console, video)."""

from __future__ import annotations

import io
import json
import re
import shutil
import tempfile
import time
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
import pytest

from mjgoals.analysis.report_page import figure_entries, write_report_page
from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.errors import UserError

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
CHROME_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1280,1600",
)


def _gl():
    from mjgoals.body.rendering import gl_available

    return gl_available()


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """A small learnt run with figures and videos (the README's main job, small)."""
    ok, why = _gl()
    if not ok:
        pytest.skip(f"no off-screen GL backend: {why}")
    from mjgoals.run.runner import run

    out = tmp_path_factory.mktemp("page") / "run"
    run(
        load_config(sets=["body.mode=kinematic", "run.timesteps=30000", "run.seed=5"]),
        out,
        progress=False,
    )
    assert main(["figures", str(out), "--random-timesteps", "3000"]) == 0
    assert (out / "report.html").is_file()  # figures writes the page
    assert main(["video", str(out), "--size", "640x360"]) == 0
    return out


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    from mjgoals.sweep import parse_grid, plan_sweep, run_sweep

    sweep = plan_sweep(
        tmp_path_factory.mktemp("sweep") / "s",
        load_config(sets=["body.mode=kinematic", "run.timesteps=1500", "run.trials=0"]),
        seeds=1,
        base_seed=3,
        grid=parse_grid(["predictor.tau_xi=5,1"]),
    )
    run_sweep(sweep, workers=2, progress=False, echo=False)
    assert main(["figures", str(sweep.out)]) == 0
    return sweep


def _text(page: Path) -> str:
    return page.read_text(encoding="utf-8")


def _refs(page_text: str) -> list[str]:
    return re.findall(r"""(?:src|href)=['"]([^'"]*)['"]""", page_text)


# ----------------------------------------------------------------------------- without a browser
@pytest.mark.slow
def test_run_page_content(full_run):
    page = write_report_page(full_run)
    text = _text(page)
    summary = json.loads((full_run / "summary.json").read_text())
    assert f"{summary['trials']:,}" in text  # the summary numbers
    for name, caption, data in figure_entries(full_run / "figures"):
        assert f"figures/{name}" in text and caption.split()[0] in text
        assert all(f"figures/{d}" in text for d in data)
    n_png = len(list((full_run / "figures").glob("*.png")))
    assert n_png >= 10 and text.count("<img ") == n_png  # every figure
    assert "<video src='videos/all_goals.mp4' autoplay muted loop playsinline" in text
    n_goal_videos = len(list((full_run / "videos").glob("goal_*.mp4")))
    assert n_goal_videos > 0 and text.count("src='videos/goal_") == n_goal_videos
    assert "[goal_generator]" in text  # the resolved config
    assert "Paper claims" not in text  # no report.json, no claims table
    for ref in _refs(text):
        assert "://" not in ref and not ref.startswith("/")  # relative only
        if not ref.startswith(("#", "data:")):
            assert (full_run / unquote(ref)).is_file(), ref


@pytest.mark.slow
def test_claims_table_and_escaping(full_run, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(full_run, d, ignore=shutil.ignore_patterns("random_run", "*.mp4"))
    claims = [
        {
            "id": 1,
            "name": "all goals <b>competent</b>",
            "paper": "§3.1",
            "statistic": "goals with ψ ≥ 0.9",
            "value": 25,
            "verdict": "holds",
            "detail": "x < y & z",
        },
        {
            "id": 2,
            "name": "no smoothing, no convergence",
            "paper": "§3.2",
            "statistic": "converged",
            "value": None,
            "verdict": "not measurable",
            "detail": "<script>alert(1)</script>",
        },
    ]
    (d / "report.json").write_text(
        json.dumps({"format": 1, "kind": "run", "directory": str(d), "claims": claims})
    )
    summary = json.loads((d / "summary.json").read_text())
    summary["mode"] = "<img src=x onerror=alert(1)>"
    (d / "summary.json").write_text(json.dumps(summary))
    text = _text(write_report_page(d))
    assert "Paper claims" in text and "1 of 2 claims hold" in text
    assert "all goals &lt;b&gt;competent&lt;/b&gt;" in text
    assert "x &lt; y &amp; z" in text
    assert "<script" not in text and "<img src=x" not in text
    assert "&lt;img src=x onerror=alert(1)&gt;" in text
    assert "class='ok'>holds" in text and "class='na'>not measurable" in text
    # videos were not copied: a note, no broken link
    assert "no videos yet" in text and "videos/" not in " ".join(_refs(text))


def test_missing_parts_are_notes(tmp_path):
    from mjgoals.run.runner import run

    d = tmp_path / "short"
    run(load_config(sets=["body.mode=kinematic", "run.timesteps=200"]), d, progress=False)
    (d / "summary.json").unlink()
    (d / "report.json").write_text("{not json")
    text = _text(write_report_page(d))
    assert "summary.json is missing" in text
    assert "no figures yet" in text and "no videos yet" in text
    assert "report.json cannot be read" in text
    assert "<pre>" in text  # the config is still shown
    with pytest.raises(UserError, match="neither a run directory"):
        write_report_page(tmp_path)
    with pytest.raises(UserError, match="not a directory"):
        write_report_page(tmp_path / "nope")


@pytest.mark.slow
def test_sweep_page(sweep_dir):
    out = sweep_dir.out
    text = _text(out / "report.html")  # written by `mjgoals figures SWEEP`
    agg = json.loads((out / "sweep.json").read_text())
    for p in agg["points"]:
        assert p["title"] in text
    for r in sweep_dir.runs:
        assert f"runs/{r.name}/report.html" in text
        assert (out / "runs" / r.name / "report.html").is_file()
    for png in (out / "figures").glob("*.png"):
        assert f"figures/{png.name}" in text
    assert "Mean competence" in text  # the sweep figures' captions
    for ref in _refs(text):
        if not ref.startswith(("#", "data:")):
            assert (out / unquote(ref)).is_file(), ref


# ----------------------------------------------------------------------------- in a browser
@pytest.fixture(scope="module")
def browser():
    if not (CHROMIUM.is_file() and CHROMEDRIVER.is_file()):
        pytest.skip(
            "Chromium is not installed (/usr/bin/chromium, /usr/bin/chromedriver: "
            "apt-get install chromium chromium-driver, as .ci/run does)"
        )
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.fail("Chromium is installed but selenium is not: pip install -e '.[test]'")

    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    for flag in CHROME_FLAGS:
        opts.add_argument(flag)
    profile = tempfile.mkdtemp(prefix="mjgoals-chromium-")
    opts.add_argument(f"--user-data-dir={profile}")
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)
    driver.set_page_load_timeout(60)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


ALL_REFS = """return Array.from(document.querySelectorAll('[src],[href]')).map(
  e => [e.tagName, e.getAttribute('src') || e.getAttribute('href'), e.src || e.href]);"""
IMAGES = """return Array.from(document.images).map(i => [i.getAttribute('src'), i.complete,
  i.naturalWidth]);"""
VIDEO = """const v = document.querySelector(arguments[0]); return v && {ready: v.readyState,
  duration: v.duration, width: v.videoWidth, height: v.videoHeight, paused: v.paused,
  time: v.currentTime, error: v.error && v.error.code,
  h264: v.canPlayType('video/mp4; codecs="avc1.640028"')};"""


def _open(driver, page: Path) -> list[dict]:
    """Load ``page`` from disk; return the console entries logged while loading it."""
    driver.get_log("browser")  # drop earlier entries
    driver.get(page.resolve().as_uri())
    deadline = time.time() + 30
    while driver.execute_script("return document.readyState") != "complete":
        assert time.time() < deadline, "page did not finish loading"
        time.sleep(0.1)
    return driver.get_log("browser")


def _check_page(driver, page: Path) -> list[dict]:
    """Screenshot not blank, every src/href an existing file inside the directory, every image
    decoded, no console errors; returns the console entries."""
    from PIL import Image

    logs = _open(driver, page)
    base = page.parent.resolve()
    for tag, raw, absolute in driver.execute_script(ALL_REFS):
        if raw.startswith("#") or raw.startswith("data:"):
            continue
        url = urlparse(absolute)
        assert url.scheme == "file", (tag, raw)
        target = Path(unquote(url.path))
        assert target.is_file(), (tag, raw)
        assert target.resolve().is_relative_to(base), (tag, raw)
    for src, complete, width in driver.execute_script(IMAGES):
        assert complete and width > 0, f"image {src} did not decode"
    shot = np.asarray(Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("RGB"))
    assert shot.shape[0] > 200 and shot.shape[1] > 200
    assert shot.std() > 10, "blank screenshot"
    assert len(np.unique(shot.reshape(-1, 3), axis=0)) > 50, "screenshot has almost no content"
    errors = [e for e in logs if e.get("level") in ("SEVERE", "ERROR")]
    assert not errors, errors
    return logs


def _is_h264_mp4(path: Path) -> bool:
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    reader.close()
    return meta.get("codec") == "h264" and path.read_bytes()[4:8] == b"ftyp"


@pytest.mark.slow
def test_run_page_in_chromium(full_run, browser):
    page = write_report_page(full_run)
    _check_page(browser, page)
    deadline = time.time() + 20
    info = browser.execute_script(VIDEO, "video[src='videos/all_goals.mp4']")
    assert info is not None, "no mosaic video element"
    if info["h264"]:  # this Chromium decodes H.264: the mosaic must load and play inline
        while (info["ready"] < 2 or info["time"] <= 0) and time.time() < deadline:
            time.sleep(0.2)
            info = browser.execute_script(VIDEO, "video[src='videos/all_goals.mp4']")
        assert info["error"] is None, info
        assert info["ready"] >= 2 and info["duration"] > 0, info
        assert info["width"] >= 5 * 256 and info["height"] >= 5 * 256, info
        assert not info["paused"] and info["time"] > 0, info  # autoplay, muted, looping
        g = browser.execute_script(VIDEO, "video[src^='videos/goal_']")
        while g["ready"] < 1 and time.time() < deadline:
            time.sleep(0.2)
            g = browser.execute_script(VIDEO, "video[src^='videos/goal_']")
        assert g["ready"] >= 1 and g["duration"] > 0 and g["width"] == 640, g
    else:  # a Chromium without proprietary codecs: check the files are H.264 mp4 instead
        for mp4 in (full_run / "videos").glob("*.mp4"):
            assert _is_h264_mp4(mp4), mp4
    assert _is_h264_mp4(full_run / "videos" / "all_goals.mp4")


@pytest.mark.slow
def test_sweep_page_in_chromium(sweep_dir, browser):
    out = sweep_dir.out
    _check_page(browser, out / "report.html")
    # each run's page, reached through its link
    for r in sweep_dir.runs:
        _check_page(browser, out / "runs" / r.name / "report.html")
