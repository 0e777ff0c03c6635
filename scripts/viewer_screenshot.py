"""Takes docs/viewer.png: starts `interlace view` on 127.0.0.1, opens it in Debian's
headless Chromium (`apt-get install chromium`), waits until the viewer has drawn and
saves a screenshot through the DevTools protocol. Not run by the tests.

    .venv/bin/python scripts/viewer_screenshot.py [DESIGN] [OUT.png]
"""

from __future__ import annotations

import base64
import json
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from websockets.sync.client import connect

VIEWER_PORT, DEVTOOLS_PORT = 8765, 9333


def _wait(url: str, seconds: float = 60.0) -> bytes:
    end = time.monotonic() + seconds
    while True:
        try:
            with urllib.request.urlopen(url, timeout=5) as r:
                return r.read()
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.3)


def main(design: str = "examples/trefoil.json", out: str = "docs/viewer.png") -> None:
    viewer = subprocess.Popen([sys.executable, "-m", "interlace", "view", design, "--port", str(VIEWER_PORT)])
    profile = tempfile.mkdtemp(prefix="interlace-chromium-")
    browser = subprocess.Popen(
        [
            "chromium",
            "--headless=new",
            "--no-sandbox",
            "--use-gl=angle",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--window-size=1600,1000",
            f"--user-data-dir={profile}",
            f"--remote-debugging-port={DEVTOOLS_PORT}",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        _wait(f"http://127.0.0.1:{VIEWER_PORT}/")
        pages = json.loads(_wait(f"http://127.0.0.1:{DEVTOOLS_PORT}/json"))
        page = next(p for p in pages if p["type"] == "page")
        with connect(page["webSocketDebuggerUrl"], max_size=None) as ws:
            calls = iter(range(1, 1000))

            def call(method: str, **params: object) -> dict:
                n = next(calls)
                ws.send(json.dumps({"id": n, "method": method, "params": params}))
                while True:
                    msg = json.loads(ws.recv())
                    if msg.get("id") == n:
                        return msg.get("result", {})

            call("Page.navigate", url=f"http://127.0.0.1:{VIEWER_PORT}/")
            time.sleep(15)  # real time: the websocket replays the scene and the GUI
            shot = call("Page.captureScreenshot", format="png")
        Path(out).write_bytes(base64.b64decode(shot["data"]))
        print(f"wrote {out}")
    finally:
        browser.terminate()
        viewer.terminate()
        browser.wait(timeout=30)
        viewer.wait(timeout=30)


if __name__ == "__main__":
    main(*sys.argv[1:])
