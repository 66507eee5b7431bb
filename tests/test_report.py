"""The HTML report of a run, opened in a real browser."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from harness.trials import protocols
from harness.trials.campaign import run_campaign
from harness.trials.runner import SetSpec

BROWSERS = ("chromium", "chromium-browser", "google-chrome")


@pytest.mark.slow
def test_the_report_opens_in_a_browser_with_its_table_gallery_and_every_picture(tmp_path):
    protocol = protocols.load("smoke", {"max_attempts": "8"})
    out = tmp_path / "run"
    run_campaign([SetSpec(protocol, "random", "three-finger", "known", 0, run_id="report")], out,
                 show_progress=False, snapshots="failures")
    page = out / "report" / "index.html"
    text = page.read_text()
    assert 'id="results"' in text and 'id="objects"' in text and 'id="failures"' in text
    assert 'id="gallery"' in text and "<img" in text and (out / "summary.png").exists()
    browser = next((shutil.which(name) for name in BROWSERS if shutil.which(name)), None)
    if browser is None:
        pytest.skip("no Chromium here (apt-get install chromium; .ci/run installs it)")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--allow-file-access-from-files", "--window-size=1280,2000"]
    dom = subprocess.run([browser, *flags, "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120)
    assert 'data-loaded="yes"' in dom.stdout and 'data-broken="0"' in dom.stdout, dom.stderr[-2000:]
    shot = tmp_path / "report.png"
    subprocess.run([browser, *flags, f"--screenshot={shot}", page.as_uri()], capture_output=True, timeout=120)
    assert shot.exists() and shot.stat().st_size > 20_000
