"""Open report.html in headless Chromium: it loads, every <img> decodes (naturalWidth>0) and
the headline section comes first, for the paper's experiments and for an optimisation (one
layout for every store kind). Skipped when ``/usr/bin/chromium`` is absent."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or (
    "/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None
)
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed")

_PROBE = """<script>
window.addEventListener('load', function () {
  var imgs = Array.from(document.images);
  var bad = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
  var d = document.createElement('pre');
  d.id = 'probe';
  var secs = Array.from(document.querySelectorAll('section')).map(function (s) { return s.id; });
  var h2 = document.querySelector('h2');
  d.textContent = 'IMAGES=' + imgs.length + ' BROKEN=' + bad.length +
    ' FIRST=' + secs[0] + ' H2=' + (h2 ? h2.textContent : '') + ' END';
  document.body.appendChild(d);
});
</script></body>"""


def _probe(html: Path, tmp_path: Path) -> str:
    """The DOM of ``html`` after load, with the probe's line (images, broken, first section,
    first h2)."""
    probe = tmp_path / "probe.html"
    probe.write_text(html.read_text().replace("</body>", _PROBE))
    proc = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--virtual-time-budget=5000",
            "--dump-dom",
            probe.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def _headline_first(dom: str) -> None:
    """The headline section comes first, and the page opens with its findings."""
    first = re.search(r"FIRST=(\S+) H2=(.*?) END", dom)
    assert first and first.group(1) == "headline", dom[-500:]
    assert first.group(2) == "What the study shows"
    head = dom[dom.index('id="headline"') :]
    assert head.index('class="lead"') < head.index("<table")  # the findings before any table
    assert "/tmp" not in dom.split('id="headline"')[0]  # no absolute store path


def test_report_html_in_chromium(store_dir, tmp_path):
    from carrynet.report.build import build_report

    root = tmp_path / "store"
    shutil.copytree(store_dir, root)
    dom = _probe(build_report(root), tmp_path)
    m = re.search(r"IMAGES=(\d+) BROKEN=(\d+)", dom)
    assert m, dom[-2000:]
    from carrynet.report.figures import FIGURES

    assert int(m.group(1)) == len(FIGURES)
    assert int(m.group(2)) == 0
    _headline_first(dom)


def test_optimize_report_html_in_chromium(optimize_store_dir, tmp_path):
    """The optimisation's report on the shared layout: its front figure and importances
    decode, the headline (the search, its finding on held-out seeds, the front) comes first,
    and every trial is a row of the collapsed trials table."""
    from carrynet.report.build import build_report

    root = tmp_path / "opt"
    shutil.copytree(optimize_store_dir, root)
    dom = _probe(build_report(root), tmp_path)
    m = re.search(r"IMAGES=(\d+) BROKEN=(\d+)", dom)
    assert m, dom[-2000:]
    # one front figure (two objectives: one pair) and the importances, none missing
    assert (int(m.group(1)), int(m.group(2))) == (2, 0)
    assert 'id="fig-front_loss_rate_mean_ts_s"' in dom and 'id="fig-importances"' in dom
    _headline_first(dom)
    head = dom[dom.index('id="headline"') : dom.index('id="verify"')]
    assert "On the held-out seeds 2..3, paired per seed:" in head
    assert "The Pareto front (training seeds)" in head
    trials = dom[dom.index('id="trials"') : dom.index('id="setup"')]
    assert trials.index("<details>") < trials.index("<table")  # collapsed
    assert trials.count("<tr") - 1 == 3  # a header row and one row per trial
