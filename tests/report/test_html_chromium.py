"""Open report.html in headless Chromium: it loads, and every <img> decodes (naturalWidth>0).
Skipped when ``/usr/bin/chromium`` is absent."""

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


def test_report_html_in_chromium(store_dir, tmp_path):
    from carrynet.report.build import build_report

    root = tmp_path / "store"
    shutil.copytree(store_dir, root)
    html = build_report(root)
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
    m = re.search(r"IMAGES=(\d+) BROKEN=(\d+)", proc.stdout)
    assert m, proc.stdout[-2000:]
    from carrynet.report.figures import FIGURES

    assert int(m.group(1)) == len(FIGURES)
    assert int(m.group(2)) == 0
    # the headline section comes first, and the page opens with its findings
    first = re.search(r"FIRST=(\S+) H2=(.*?) END", proc.stdout)
    assert first and first.group(1) == "headline", proc.stdout[-500:]
    assert first.group(2) == "What the study shows"
    head = proc.stdout[proc.stdout.index('id="headline"') :]
    assert head.index('class="lead"') < head.index("<table")  # the findings before any table
    assert "/tmp" not in proc.stdout.split('id="headline"')[0]  # no absolute store path
