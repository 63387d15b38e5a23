"""The live viser view, opened in a real headless browser, shows the arm and follows ``update``.

A Chromium (Debian's ``chromium`` package; ``.ci/run`` installs it when missing) is started by
the test with software WebGL, and driven over its DevTools protocol: it opens the view's page,
and screenshots are taken until the scene has arrived (WebGL in software takes seconds). The
arm is found by its colour; after ``view.update`` to another configuration the arm's pixels
must have moved. Skipped only when no browser is installed, saying so.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import shutil
import socket
import subprocess
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qpik

pytest.importorskip("viser")
Image = pytest.importorskip("PIL.Image")
sync_client = pytest.importorskip("websockets.sync.client")

from qpik.errors import InvalidInputError  # noqa: E402
from qpik.viz.live import ARM_RGB, TARGET_RGB, live  # noqa: E402

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
SIZE = (640, 480)  # window [px]
CLOSE = 40.0  # RGB distance still counted as a colour (shading, antialiasing) [0-255]
WAIT = 120.0  # longest wait for the page to show what is asked [s]
ARM_PX = 100  # fewest arm-coloured pixels of a drawn arm: links ~3 px wide, >= 40 px long [px]


def _browser() -> str:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    pytest.skip(
        "no headless browser: chromium is not installed here and could not be installed "
        "(.ci/run runs `apt-get install -y chromium`; on Debian/Ubuntu install it as root)"
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Page:
    """One browser tab over the DevTools protocol: navigate, screenshot."""

    def __init__(self, ws: Any) -> None:
        self.ws, self.id = ws, 0

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self.id += 1
        self.ws.send(json.dumps({"id": self.id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv(timeout=WAIT))
            if msg.get("id") == self.id:
                assert "error" not in msg, msg
                return msg["result"]

    def screenshot(self) -> np.ndarray:
        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), dtype=float)

    def wait_for(self, ok: Any) -> np.ndarray:
        """Screenshots until ``ok(image)`` holds (or the last one after :data:`WAIT`)."""
        end = time.monotonic() + WAIT
        while True:
            shot = self.screenshot()
            if ok(shot) or time.monotonic() > end:
                return shot
            time.sleep(1.0)


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[int]:
    """A headless Chromium; yields its DevTools port."""
    port = _free_port()
    profile = tmp_path_factory.mktemp("chromium")
    args = [
        _browser(), "--headless", "--no-sandbox", "--disable-dev-shm-usage",
        "--use-gl=swiftshader", "--enable-unsafe-swiftshader", "--no-first-run",
        f"--user-data-dir={profile}", f"--remote-debugging-port={port}",
        f"--window-size={SIZE[0]},{SIZE[1]}", "about:blank",
    ]  # fmt: skip
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 60.0
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/json/version").close()
                break
            except OSError:
                assert time.monotonic() < end, "chromium did not open its DevTools port in 60 s"
                time.sleep(0.5)
        yield port
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@contextlib.contextmanager
def open_page(port: int, url: str) -> Iterator[Page]:
    """A new tab of the browser on ``url``, closed afterwards."""
    request = urllib.request.Request(f"http://127.0.0.1:{port}/json/new?{url}", method="PUT")
    with urllib.request.urlopen(request) as r:
        target = json.load(r)
    try:
        with sync_client.connect(target["webSocketDebuggerUrl"], max_size=None) as ws:
            yield Page(ws)
    finally:
        urllib.request.urlopen(f"http://127.0.0.1:{port}/json/close/{target['id']}").close()


def _mask(shot: np.ndarray, rgb: tuple[int, int, int]) -> np.ndarray:
    return np.linalg.norm(shot - np.array(rgb, dtype=float), axis=2) < CLOSE


@pytest.mark.parametrize(
    ("robot", "q1", "q2"),
    [
        (qpik.robots.paper_arm(), np.full(5, 0.5), np.array([1.5, 0.1, 0.9, -0.4, 0.0])),
        (qpik.robots.example_arm7(), np.full(7, 0.3), np.array([1.2, 0.9, 0, -1.0, 0, 0.5, 0])),
    ],
    ids=["dh", "urdf"],
)
def test_the_page_shows_the_arm_and_follows_update(
    browser: int, robot: Any, q1: np.ndarray, q2: np.ndarray, tmp_path: Path
) -> None:
    view = live(robot, q=q1, port=_free_port())
    view.update(q1, target=robot.position(q2))
    with view, open_page(browser, view.url) as page:
        first = page.wait_for(
            lambda s: _mask(s, ARM_RGB).sum() > ARM_PX and _mask(s, TARGET_RGB).any()
        )
        Image.fromarray(first.astype(np.uint8)).save(tmp_path / "first.png")
        arm = _mask(first, ARM_RGB)
        assert arm.sum() > ARM_PX, f"no arm on the page (screenshot: {tmp_path / 'first.png'})"
        assert _mask(first, TARGET_RGB).sum() > 30  # the target sphere
        view.update(q2)

        def moved(shot: np.ndarray) -> bool:
            return np.logical_xor(_mask(shot, ARM_RGB), arm).sum() > 0.5 * arm.sum()

        second = page.wait_for(moved)
        Image.fromarray(second.astype(np.uint8)).save(tmp_path / "second.png")
        assert moved(second), f"the arm did not move (screenshots in {tmp_path})"
        assert _mask(second, ARM_RGB).sum() > ARM_PX


def test_bad_arguments_fail_before_a_server_starts() -> None:
    with pytest.raises(InvalidInputError, match="port"):
        live(qpik.robots.paper_arm(), port=80)
    with pytest.raises(InvalidInputError, match="q"):
        live(qpik.robots.paper_arm(), q=np.zeros(3), port=_free_port())
