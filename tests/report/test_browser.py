"""The report opened in headless Chromium (Debian's ``chromium``), with the network cut where the system
allows it: no console message, every section rendered, a screenshot of each kind of result."""

from __future__ import annotations

import os

import pytest

from planecal.report.browser import chromium, open_in_chromium
from planecal.report.html import report_sections, write_report

if chromium() is None:  # CI installs it (.ci/run); elsewhere say why the test does not run
    if os.environ.get("CI"):
        raise RuntimeError("chromium is missing on CI: .ci/run installs it (apt-get install -y chromium)")
    pytest.skip("no chromium here (apt-get install -y chromium)", allow_module_level=True)


@pytest.fixture(scope="module")
def pages(tmp_path_factory, single_result, rig_result, twoplane_camera):
    d = tmp_path_factory.mktemp("pages")
    out = {}
    for kind, result, kw in (("single", single_result, {}), ("rig", rig_result, {}),
                             ("twoplane", twoplane_camera, {"bootstrap_trials": 8})):
        out[kind] = write_report(result, d / f"{kind}.html", **kw)
    return out


@pytest.mark.parametrize("kind", ["single", "rig", "twoplane"])
def test_report_renders_in_chromium(pages, kind, tmp_path):
    shot = tmp_path / f"{kind}.png"
    run = open_in_chromium(pages[kind], screenshot=shot, window=(1400, 2000))
    assert run.console == [], run.console[:3]
    body = run.body_attributes()
    assert body["data-report-kind"] == kind
    assert body["data-report-ok"] == "true", body
    secs = run.sections()
    assert list(secs) == report_sections(kind)
    assert all(v == "yes" for v in secs.values()), secs
    assert shot.stat().st_size > 20_000  # a picture, not a blank page


def test_the_browser_check_sees_errors(tmp_path):
    """The check itself: a page with a script error and a blocked network load is caught."""
    bad = tmp_path / "bad.html"
    bad.write_text('<!DOCTYPE html><html><head><meta http-equiv="Content-Security-Policy" content="default-src '
                   "'none'; script-src 'unsafe-inline'\"></head><body><img src=\"http://192.0.2.1/x.png\">"
                   "<script>undefined_function();</script></body></html>")
    run = open_in_chromium(bad)
    assert any("undefined_function" in m for m in run.console)
    assert any("Content Security Policy" in m for m in run.console)
