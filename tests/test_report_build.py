"""The whole report from a synthetic results folder (two studies, and inflow snapshots in a
non-study folder): every figure in PNG and SVG, every table in CSV, Markdown and LaTeX, one
self-contained page, and that page rendered in headless Chromium with every figure loaded."""

import json
import re
import shutil
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import pandas as pd
import pytest

from sphflow.report.build import build_report
from test_report_synthetic import write_calibration_study, write_onset_study, write_snapshots

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-quic",
                 "--no-first-run", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("results")
    write_calibration_study(root / "calibration")
    write_onset_study(root / "onset")
    (root / "check" / "inflow_2d").mkdir(parents=True)
    write_snapshots(root / "check" / "inflow_2d")  # as `sphflow check inflow_2d` leaves them, outside any study
    return build_report(root)


def _visible_text(page: str) -> str:
    page = re.sub(r'src="data:[^"]*"', "", page)
    return re.sub(r"<[^>]+>", " ", page)


def test_every_figure_and_table_is_written_in_every_format(report):
    figures = report.parent / "figures"
    stems = {p.stem for p in figures.glob("*.png")}
    assert stems == {p.stem for p in figures.glob("*.svg")}
    assert {"onset_map", "stability_map", "calibration_beta_vs_alpha", "calibration_beta_vs_dp",
            "calibration_xi_vs_alpha", "calibration_xi_vs_dp", "calibration_cost_vs_error_alpha",
            "calibration_cost_vs_error_dp", "calibration_profiles", "onset_profiles", "check_inflow_2d_inflow"} <= stems
    tables = report.parent / "tables"
    names = {p.stem for p in tables.glob("*.csv")}
    assert names == {p.stem for p in tables.glob("*.md")} == {p.stem for p in tables.glob("*.tex")}
    assert {"calibration_cv_rmse_vs_alpha", "calibration_cv_rmse_vs_dp", "onset_boundary", "stability",
            "provenance_runs", "provenance_versions"} <= names
    cv = pd.read_csv(tables / "calibration_cv_rmse_vs_dp.csv")
    assert cv["dp_mm"].tolist() == [3.5, 4.5, 6.0, 7.0] and cv["cv_rmse_percent"].iloc[0] == 0.0
    boundary = pd.read_csv(tables / "onset_boundary.csv")
    assert boundary["fr0_onset"].tolist() == pytest.approx([3.0, 2.1])


def test_page_is_self_contained_and_says_what_is_missing(report):
    page = report.read_text(encoding="utf-8")
    assert not re.search(r'(src|href)="(https?:)?//', page)  # works offline
    assert page.count('<img src="data:image/png;base64,') == len(list((report.parent / "figures").glob("*.png")))
    text = _visible_text(page)
    assert not re.search(r"\bnan\b", text, re.IGNORECASE)
    assert "–" in text and "marks a value that is missing" in text
    assert "Kolarević et al. (2015)" in text and "NOT DRAWN: its data is not filled in yet" in text
    assert "the finest run (Δp0 = 3.5 mm" in text  # reference profile named in the captions
    assert "measured β = 22.5°" in text
    assert "worker died (out of memory)" in text and "fluid penetrated the wall" in text  # failures and why
    assert "0123456789ab" in text and "numba" in text  # provenance


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _webdriver(port: int, method: str, path: str, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", data=data, method=method,
                                 headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=60) as resp:
        return json.loads(resp.read())["value"]


CHECK_IMAGES = """
const imgs = Array.from(document.images);
return {count: imgs.length,
        broken: imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.alt.slice(0, 60)),
        text: document.body.innerText};
"""


@pytest.mark.skipif(not (CHROMIUM.exists() and CHROMEDRIVER.exists()),
                    reason="needs Debian chromium and chromium-driver (/usr/bin/chromium, /usr/bin/chromedriver): "
                           "apt-get install -y chromium chromium-driver")
def test_every_figure_loads_in_headless_chromium(report, tmp_path):
    port = _free_port()
    driver = subprocess.Popen([str(CHROMEDRIVER), f"--port={port}"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        for _ in range(100):
            try:
                _webdriver(port, "GET", "/status")
                break
            except OSError:
                time.sleep(0.1)
        caps = {"capabilities": {"alwaysMatch": {"browserName": "chrome", "goog:chromeOptions": {
            "binary": str(CHROMIUM), "args": CHROMIUM_ARGS + [f"--user-data-dir={tmp_path / 'profile'}"]}}}}
        session = _webdriver(port, "POST", "/session", caps)["sessionId"]
        try:
            _webdriver(port, "POST", f"/session/{session}/url", {"url": report.as_uri()})
            result = _webdriver(port, "POST", f"/session/{session}/execute/sync", {"script": CHECK_IMAGES, "args": []})
        finally:
            _webdriver(port, "DELETE", f"/session/{session}")
    finally:
        driver.terminate()
        driver.wait(timeout=10)
    shutil.rmtree(tmp_path / "profile", ignore_errors=True)
    assert result["count"] == len(list((report.parent / "figures").glob("*.png"))) >= 10
    assert result["broken"] == []
    assert not re.search(r"\bnan\b", result["text"], re.IGNORECASE)
