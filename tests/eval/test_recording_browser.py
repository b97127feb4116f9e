"""A freshly written recording, opened in rerun's web viewer inside headless Chromium.

The viewer draws into one WebGL canvas, so the checks are made on the rendered pixels: the map
view holds the colours of the odometry and of the accepted loops (a blank view or an error panel
has neither), and neither the page nor the viewer logged an error.

Needs Debian's ``chromium`` and the ``playwright`` Python package (it drives the system browser;
no browser download). Skips with the reason when either is missing, except under ``CI=true``,
where it fails (``.ci/run`` installs both).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import cv2
import numpy as np
import pytest

from loopgraph.eval import recording_layout
from tests.eval.test_recording import _run

CHROMIUM = Path("/usr/bin/chromium")
VIEWPORT = {"width": 1600, "height": 1000}
DEADLINE = 45.0  # [s] for the viewer to draw the map; the whole test stays well under a minute
# Enough pixels of a colour that a line of it is drawn, not one anti-aliased speck.
MIN_PIXELS = 30
# The page's own log lines when a request fails; they name no address, so they are excused only
# when every failed request was one the test blocked (the viewer's telemetry, version check,
# examples list and web fonts are off-machine: nothing here may reach the network).
NETWORK_NOISE = ("Failed to load resource: net::ERR_", "TypeError: Failed to fetch")


def _is_loopback(url: str) -> bool:
    return urllib.parse.urlsplit(url).hostname in ("127.0.0.1", "localhost", "::1")


def _viewer_errors(messages: list[str], failed: list[str]) -> list[str]:
    """The page errors, console errors and rerun ERROR lines that are not the blocked requests'."""
    errors = [f"request failed: {url}" for url in failed if _is_loopback(url)]
    for m in messages:
        first = m.splitlines()[0] if m else m
        # rerun's own log lines start with their level ("ERROR re_viewer ..."), whatever the console level
        logged_error = first.split(": ", 1)[-1].startswith("ERROR")
        if not (first.startswith(("pageerror", "console.error")) or logged_error):
            continue
        if any(noise in first for noise in NETWORK_NOISE) and failed and not errors:
            continue
        errors.append(first)
    return errors


def _missing() -> str | None:
    if not CHROMIUM.is_file():
        return f"{CHROMIUM} not found (apt-get install chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright Python package is not installed"
    if shutil.which("rerun", path=str(Path(sys.executable).parent)) is None:
        return "no rerun executable beside this Python"
    return None


@pytest.fixture(scope="module")
def browser_ready():
    reason = _missing()
    if reason is not None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(reason)
        pytest.skip(reason)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_http(url: str, timeout: float) -> None:
    end = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2):
                return
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)


def _wait_for_port(port: int, timeout: float) -> None:
    end = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=2):
                return
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)


@contextlib.contextmanager
def _viewer(rrd: Path, log: Path):
    """Serve ``rrd`` with rerun's web viewer on free loopback ports; yield the page address."""
    web, grpc = _free_port(), _free_port()
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent))
    command = [
        rerun, str(rrd), "--web-viewer", "--web-viewer-port", str(web), "--port", str(grpc),
        "--bind", "127.0.0.1", "--renderer", "webgl",
    ]  # fmt: skip
    with log.open("w") as out:
        # Own session: the wrapper may start the viewer binary, and both must be stopped.
        server = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        _wait_for_http(f"http://127.0.0.1:{web}/", timeout=20)
        _wait_for_port(grpc, timeout=20)  # the page connects once, at load
        source = f"rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        yield f"http://127.0.0.1:{web}/?url={source}&renderer=webgl"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait(timeout=10)


def _pixels_near(image_bgr: np.ndarray, rgb: tuple[int, ...], tolerance: int = 30) -> int:
    """How many pixels lie within ``tolerance`` grey levels (per channel) of the colour."""
    target = np.array(rgb[:3][::-1], dtype=np.int16)
    return int(np.count_nonzero(np.all(np.abs(image_bgr.astype(np.int16) - target) <= tolerance, axis=2)))


def _map_region(image_bgr: np.ndarray) -> np.ndarray:
    """The map view of the default blueprint: the top of the first of the three columns.

    The viewport sits between the blueprint panel (left) and the selection panel (right); the map
    takes the first 3 of 7 column shares and the top 3 of 4 rows of that column.
    """
    height, width = image_bgr.shape[:2]
    left, right = int(0.13 * width), int(0.80 * width)
    column = left + (right - left) * 3 // 7
    return image_bgr[int(0.06 * height) : int(0.55 * height), left:column]


def _map_colours(region: np.ndarray) -> dict[str, int]:
    # (the fake run's optimised trajectory is its ground truth, drawn on top of it: not counted)
    return {
        "odometry": _pixels_near(region, recording_layout.ODOMETRY_COLOUR),
        "accepted loops": _pixels_near(region, recording_layout.ACCEPTED_COLOUR),
    }


def test_the_map_view_is_drawn_in_the_web_viewer(browser_ready, tmp_path):
    from playwright.sync_api import sync_playwright

    rrd = tmp_path / "small.rrd"
    _run(rrd, application_id="browser-test")
    messages: list[str] = []
    failed: list[str] = []
    shot = tmp_path / "viewer.png"
    with _viewer(rrd, tmp_path / "viewer.log") as url, sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=str(CHROMIUM),
            args=[
                "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                "--ignore-gpu-blocklist", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                # Off-machine names do not resolve: nothing reaches the network. (Not page.route: it
                # buffers responses, and the viewer's gRPC-web stream never ends.)
                "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
            ],
        )  # fmt: skip
        try:
            page = browser.new_page(viewport=VIEWPORT)
            page.on("console", lambda m: messages.append(f"console.{m.type}: {m.text}"))
            page.on("pageerror", lambda e: messages.append(f"pageerror: {e}"))
            page.on("requestfailed", lambda r: failed.append(r.url))
            page.goto(url)
            end = time.monotonic() + DEADLINE
            while True:
                page.screenshot(path=str(shot))
                colours = _map_colours(_map_region(cv2.imread(str(shot))))
                if min(colours.values()) >= MIN_PIXELS or time.monotonic() > end:
                    break
                time.sleep(1.0)
        finally:
            browser.close()
    viewer_log = (tmp_path / "viewer.log").read_text(errors="replace")
    assert min(colours.values()) >= MIN_PIXELS, f"map view not drawn: {colours} (screenshot {shot})"
    errors = _viewer_errors(messages, failed)
    assert errors == [], "\n".join(errors)
    assert [line for line in viewer_log.splitlines() if "ERROR" in line] == []


def test_only_the_blocked_requests_excuse_network_errors():
    noise = "console.error: Failed to load resource: net::ERR_FAILED"
    assert _viewer_errors([noise], ["https://tel.rerun.io/api/pog"]) == []
    assert _viewer_errors([noise], []) == [noise]
    local = "http://127.0.0.1:9/x.rrd"
    assert _viewer_errors([noise], [local]) == [f"request failed: {local}", noise]
    logged = "console.log: ERROR re_viewer: bad chunk"
    assert _viewer_errors([logged], []) == [logged]
    assert _viewer_errors(["console.debug: const vec4 ERROR_RGBA"], []) == []


def test_pixel_colour_count():
    image = np.zeros((4, 4, 3), np.uint8)
    image[1:3, 1:3] = recording_layout.ODOMETRY_COLOUR[::-1]  # BGR
    assert _pixels_near(image, recording_layout.ODOMETRY_COLOUR) == 4
    assert _pixels_near(image, recording_layout.ACCEPTED_COLOUR) == 0
