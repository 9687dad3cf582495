"""A headless Chromium for the tests that render a report page (Debian's chromium package)."""

from __future__ import annotations

import base64
import json
import re
import shutil
import struct
import subprocess
from pathlib import Path

HEADLESS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--no-first-run"]
IMAGE_PROBE = """<script>window.addEventListener("load", () => {
  const imgs = [...document.images].map(i => ({complete: i.complete, width: i.naturalWidth, height: i.naturalHeight}));
  const pre = document.createElement("pre"); pre.id = "image-probe"; pre.textContent = JSON.stringify(imgs);
  document.body.appendChild(pre);
});</script>"""
SKIP_REASON = "Chromium not found: install Debian's chromium package (apt-get install chromium) to render the report"


def chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def png_width(data: bytes) -> int:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">I", data[16:20])[0]


def data_uri_widths(page: str) -> list[int]:
    """The width each <img> data URI's PNG header states, in page order."""
    srcs = re.findall(r'<img src="([^"]+)"', page)
    return [png_width(base64.b64decode(s.split(",", 1)[1])) for s in srcs]


def rendered(browser: str, page: str, workdir: Path) -> tuple[list[dict], str]:
    """The page loaded in headless Chromium: each image as decoded (complete, width, height) and the DOM."""
    probed = workdir / "probed.html"
    probed.write_text(page.replace("</body>", IMAGE_PROBE + "</body>"), encoding="utf-8")
    dom = subprocess.run([browser, *HEADLESS, f"--user-data-dir={workdir / 'profile'}", "--virtual-time-budget=10000",
                          "--dump-dom", probed.as_uri()], capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="image-probe">(.*?)</pre>', dom.stdout, re.S)
    assert m, dom.stderr[-2000:]
    return json.loads(m.group(1).replace("&quot;", '"')), dom.stdout
