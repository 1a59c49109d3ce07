"""The demo's HTML report in a real headless Chromium (Debian's package, driven by Playwright).

``make test`` installs ``chromium`` when it is missing; this test skips only where no
package manager exists (it says so). No browser is downloaded (no ``playwright install``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "test-artifacts"
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _chromium() -> str:
    if Path(CHROMIUM).exists():
        return CHROMIUM
    if shutil.which("apt-get") is None:
        pytest.skip("Debian's chromium is not installed and there is no apt-get to install "
                    "it (make test installs it where a package manager exists)")
    pytest.fail("chromium is missing: run `make test` (it installs Debian's chromium) or "
                "`apt-get install -y chromium`")


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "ornithopter.cli", "demo", "--quick", "--out",
                           str(out)], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    return out / "report.html"


def test_report_is_self_contained(report: Path) -> None:
    html = report.read_text(encoding="utf-8")
    # no network: nothing loaded from elsewhere
    assert not re.search(r"""(src|href)\s*=\s*["'](https?:)?//""", html)
    assert "<script" not in html.lower()
    n_img = html.count("<img ")
    assert n_img >= 8
    assert html.count("<figcaption>") == n_img
    assert html.count('src="data:image/png;base64,') == n_img
    for key in ("vehicle", "flight", "processing", "identification", "trim", "linear",
                "control", "closed_loop"):
        assert f'<section id="{key}">' in html


def test_report_renders_in_chromium(report: Path) -> None:
    exe = _chromium()
    sync_api = pytest.importorskip("playwright.sync_api")
    ARTIFACTS.mkdir(exist_ok=True)
    errors: list[str] = []
    requests: list[str] = []
    with sync_api.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            str(report.parent / "chromium-profile"), executable_path=exe, headless=True,
            args=ARGS, viewport={"width": 1200, "height": 900})
        try:
            page = ctx.new_page()
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(report.as_uri(), wait_until="load")
            sizes = page.eval_on_selector_all(
                "figure img",
                "els => els.map(e => [e.complete, e.naturalWidth, e.naturalHeight,"
                " e.getBoundingClientRect().width, e.getBoundingClientRect().height])")
            captions = page.eval_on_selector_all("figure figcaption",
                                                 "els => els.map(e => e.innerText)")
            statuses = page.eval_on_selector_all("#summary .status",
                                                 "els => els.map(e => e.innerText)")
            page.screenshot(path=str(ARTIFACTS / "report.png"), full_page=True)
        finally:
            ctx.close()
    assert errors == []
    assert all(u.startswith(("file:", "data:")) for u in requests), requests
    assert len(sizes) >= 8
    for complete, nw, nh, w, h in sizes:
        assert complete and nw > 0 and nh > 0 and w > 0 and h > 0
    assert len(captions) == len(sizes) and all(c.strip() for c in captions)
    assert len(statuses) == 8
    assert (ARTIFACTS / "report.png").stat().st_size > 10_000
