"""``--report DIR``: one self-contained HTML page (tables, embedded figures, provenance),
opened in headless Chromium (Debian's ``chromium``; skipped with the reason where it is
absent): it loads with no console error, every embedded figure decodes, and the screenshot
is not blank. The console check is itself checked on a page that does log an error."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from conftest import run_cli

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed "
                                    "(Debian: apt-get install chromium; .ci/run installs it)")
#: put first in a copy of the page's <head>: every console.error/warn, uncaught error, failed
#: resource and CSP violation is logged again as "[error] ..." (Chromium's log gives every
#: console line as INFO, whatever its level)
PROBE_HEAD = """<script>
const tag = (k) => (...a) => console.log('[' + k + '] ' + a.join(' '));
console.error = tag('error'); console.warn = tag('warning');
window.addEventListener('error', (e) => console.log('[error] ' + (e.message ||
  ('resource ' + (e.target && (e.target.alt || e.target.src || e.target.href))))), true);
window.addEventListener('unhandledrejection', (e) => console.log('[error] rejection ' + e.reason));
document.addEventListener('securitypolicyviolation', (e) => console.log('[error] csp ' + e.violatedDirective));
</script>"""
#: before </body>: one console line per image, an error for one that did not decode
PROBE = """<script>window.addEventListener('load', () => { for (const i of document.images)
{ if (i.naturalWidth > 0) console.log('image ok ' + i.naturalWidth + 'x' + i.naturalHeight);
else console.log('[error] image broken ' + i.alt); } console.log('probe done ' + document.images.length);
});</script>"""


def probed(text: str) -> str:
    head = text.index("<head>") + len("<head>") if "<head>" in text else 0
    text = text[:head] + PROBE_HEAD + text[head:]
    return text.replace("</body>", PROBE + "</body>")


def chromium(page: Path, shot: Path) -> str:
    """Load ``page`` headless, screenshot it; -> Chromium's log (console lines included)."""
    p = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                        "--no-first-run", "--no-default-browser-check", "--disable-extensions",
                        f"--user-data-dir={shot.parent / 'chromium-profile'}",
                        "--enable-logging=stderr", "--v=0", "--hide-scrollbars",
                        "--window-size=1200,2400", "--virtual-time-budget=5000",
                        f"--screenshot={shot}", page.as_uri()],
                       capture_output=True, text=True, timeout=120)
    assert shot.exists(), p.stderr[-3000:]
    return p.stdout + p.stderr


def console(log: str) -> list[str]:
    """The message of each console line in Chromium's log."""
    return re.findall(r":CONSOLE[^\]]*\]\s+\"(.*?)\", source", log)


def errors(lines: list[str]) -> list[str]:
    return [m for m in lines if m.startswith("[error]")]


def not_blank(png: Path) -> float:
    """Fraction of the screenshot's pixels that are not white."""
    import matplotlib.image as mpimg
    import numpy as np
    img = mpimg.imread(png)[..., :3]
    return float(np.mean(np.any(img < 0.9, axis=-1)))


@pytest.mark.slow  # a run and four figures: 6.5 s on a loaded host
def test_run_report_is_one_self_contained_page(tmp_path):
    code, out, err = run_cli("run", "case1", "--plant", "reference", "--duration", "0.5",
                             "--report", str(tmp_path / "rep"))
    assert code == 0, err
    page = tmp_path / "rep" / "case1_report.html"
    text = page.read_text(encoding="utf-8")
    imgs = re.findall(r'<img alt="([^"]+)" src="data:image/png;base64,', text)
    assert {"case1 trajectory", "case1 errors", "case1 commands", "case1 torques"} <= set(imgs)
    assert (tmp_path / "rep" / "recordings" / "case1_ftc_reference.csv").exists()
    assert not re.search(r'(src|href)="(?!data:)', text)  # nothing outside the page
    for want in ("Provenance", "version: wmr-hil", "plant (link)", "sensors", "ftc", "Results"):
        assert want in text, want


@needs_chromium
@pytest.mark.slow
def test_report_in_headless_chromium(tmp_path):
    code, out, err = run_cli("compare", "case2", "--plant", "reference",
                             "--controllers-list", "pid,ftc", "--report", str(tmp_path / "rep"))
    assert code == 0, err
    page = tmp_path / "rep" / "case2_report.html"
    probe = tmp_path / "probe.html"
    probe.write_text(probed(page.read_text(encoding="utf-8")), encoding="utf-8")
    log = chromium(probe, tmp_path / "shot.png")
    lines = console(log)
    n = page.read_text(encoding="utf-8").count("<img ")
    assert f"probe done {n}" in lines, log[-3000:]
    assert not errors(lines), lines
    assert sum(m.startswith("image ok ") for m in lines) == n >= 5
    assert "case2 fault estimates" in page.read_text(encoding="utf-8")
    frac = not_blank(tmp_path / "shot.png")
    assert frac > 0.05, frac
    shutil.copy(tmp_path / "shot.png", tmp_path / "rep" / "screenshot.png")
    # the check can fail: a page with a broken image and a console error is caught
    bad = tmp_path / "bad.html"
    bad.write_text(probed('<html><head></head><body><img alt="missing" src="data:image/png;base64,AAAA">'
                          '<script>console.error("deliberate"); undefinedCall()</script></body></html>'))
    bad_errors = errors(console(chromium(bad, tmp_path / "bad.png")))
    assert "[error] deliberate" in bad_errors and "[error] image broken missing" in bad_errors
    assert any("undefinedCall" in m for m in bad_errors), bad_errors


@needs_chromium
@pytest.mark.slow
def test_campaign_report_page(tmp_path, shared_dir):
    import textwrap
    root = Path(__file__).resolve().parents[2]
    camp = (root / "configs/campaigns/smoke.toml").read_text(encoding="utf-8")
    camp = re.sub(r"= \[1\.5, 2\.0\]", "= [1.5]", camp)
    camp = re.sub(r"(?m)^n = \d+", "n = 2", camp)
    (tmp_path / "scenarios").mkdir()
    shutil.copy(root / "configs/campaigns/scenarios/smoke_base.toml", tmp_path / "scenarios")
    (tmp_path / "tiny.toml").write_text(camp, encoding="utf-8")
    code, out, err = run_cli("campaign", str(tmp_path / "tiny.toml"), "--workers", "1",
                             "--out", str(tmp_path / "runs"), "--no-progress", "--no-dashboard")
    assert code == 0, err
    code, out, err = run_cli("campaign", "report", str(tmp_path / "runs"), "--report",
                             str(tmp_path / "rep"))
    assert code == 0, err
    page = tmp_path / "rep" / "campaign_smoke_report.html"
    text = page.read_text(encoding="utf-8")
    assert "faults[1].value = fault 2" in text and "<img " in text, textwrap.shorten(text, 500)
    probe = tmp_path / "probe.html"
    probe.write_text(probed(text), encoding="utf-8")
    lines = console(chromium(probe, tmp_path / "shot.png"))
    assert not errors(lines) and f"probe done {text.count('<img ')}" in lines, lines
    assert not_blank(tmp_path / "shot.png") > 0.05
