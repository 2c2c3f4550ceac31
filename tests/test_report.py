"""A report that stands alone: HTML in a real browser, a PDF whose text says which run it is, labelled
figures, the width's error bars, and red cells from the criteria's thresholds."""

import html
import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from conftest import scene_text
from mpiforce import load_scene, read_result, run_scene
from mpiforce.analysis.criteria import WARN_MIN_ESS
from mpiforce.analysis.report import report_figures, write_report


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """A short run (so it has warnings) and its report: ``(run file, report folder)``."""
    from mpi4py import MPI
    tmp = tmp_path_factory.mktemp("report")
    path = tmp / "s.toml"
    path.write_text(scene_text("report-test", packing={"kind": "hexagonal", "layers": 4}, load={"overload": 5.0},
                               sampler=dict(chains=2, sweeps=600, burn_in=50, seed=3, trace_draws=64)))
    run_scene(load_scene(path), MPI.COMM_SELF, out_path=tmp / "o.h5")
    write_report(tmp / "o.h5", tmp / "rep")
    return tmp / "o.h5", tmp / "rep"


CHECK = """<script>
window.addEventListener('load', () => {
  // After 'load' every image has been fetched and decoded, or has failed (naturalWidth 0).
  const images = [...document.images].map(i => [i.alt, i.complete ? i.naturalWidth : 0, i.naturalHeight]);
  const table = document.querySelector('#per-depth');
  const out = {images: images, rows: table ? table.querySelectorAll('tr').length - 1 : -1,
               bad: document.querySelectorAll('#per-depth td.bad').length, title: document.title};
  const pre = document.createElement('pre');
  pre.id = 'browser-check';
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>"""


def in_browser(page, tmp_path) -> dict:
    """Open ``page`` (HTML text) in headless Chromium; what a script in it saw once everything loaded."""
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("no chromium on PATH (Debian's package 'chromium'; scripts/install adds it)")
    probe = tmp_path / "probe.html"
    probe.write_text(page.replace("</body>", CHECK + "</body>"))
    proc = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=20000",
                           "--dump-dom", probe.as_uri()], capture_output=True, text=True, timeout=180)
    found = re.search(r'<pre id="browser-check">(.*?)</pre>', proc.stdout, re.S)
    assert found, f"the check did not run in chromium: {proc.stderr[-2000:]}"
    return json.loads(html.unescape(found.group(1)))


def test_report_html_in_a_real_browser_every_image_decodes_and_the_table_is_there(report, tmp_path):
    _, rep = report
    page = (rep / "report.html").read_text()
    seen = in_browser(page, tmp_path)
    names = [name for name, _, _ in seen["images"]]
    assert names == ["G_profiles", "G_map", "G_err_map", "broadening", "convergence_maps", "traces_and_ranks",
                     "autocorrelation"]
    assert all(w > 500 and h > 300 for _, w, h in seen["images"]), seen["images"]
    assert seen["rows"] == 4 and seen["bad"] > 0 and seen["title"] == "mpiforce report: report-test"


def test_the_browser_check_sees_a_broken_image(report, tmp_path):
    """Negative control: one image's data damaged, the browser cannot decode it."""
    _, rep = report
    page = (rep / "report.html").read_text()
    start = page.index("data:image/png;base64,") + len("data:image/png;base64,")
    broken = page[:start] + "AAAA" + page[start + 200:]
    seen = in_browser(broken, tmp_path)
    assert seen["images"][0][1] == 0 and all(w > 0 for _, w, _ in seen["images"][1:])


def test_the_pdf_says_which_run_it_is_on_pages_of_one_size(report):
    run_file, rep = report
    pdf = (rep / "report.pdf").read_bytes()
    boxes = re.findall(rb"/MediaBox \[([^\]]*)\]", pdf)
    assert len(boxes) >= 9 and len(set(boxes)) == 1, set(boxes)  # 2 text pages and 7 figures, one size
    if shutil.which("pdftotext") is None:
        pytest.skip("no pdftotext (Debian's poppler-utils) to read the PDF's text")
    text = subprocess.run(["pdftotext", "-layout", str(rep / "report.pdf"), "-"], capture_output=True, text=True,
                          check=True).stdout
    r = read_result(run_file)
    for needle in ("mpiforce report: report-test", "stop reason: sweeps", "ranks: 1 rank", "writer: gather",
                   f"mpiforce version: {r.version}", "wall time:", "worst rhat", 'kind = "hexagonal"',
                   "WARNING: loaded: smallest bulk ESS"):
        assert needle in text, needle
    assert re.search(r"^\s+4\s+1\.00000", text, re.M)  # the table's row for z = 4


def test_figures_label_every_axis_and_tick_depth_in_integers(report):
    run_file, _ = report
    figures, _ = report_figures(read_result(run_file))
    for name, _, fig in figures:
        for ax in fig.axes:
            if not ax.get_visible() or ax.get_label() == "<colorbar>":
                continue
            assert ax.get_xlabel() and ax.get_ylabel(), (name, ax.get_title())
            if ax.get_ylabel().startswith("depth") or ax.get_xlabel().startswith("depth"):
                axis = ax.yaxis if ax.get_ylabel().startswith("depth") else ax.xaxis
                ticks = [t for t in axis.get_majorticklocs() if 1 <= t <= 4]
                assert ticks and all(float(t).is_integer() for t in ticks), (name, ticks)
        assert fig.get_size_inches().tolist() == [11.69, 8.27], name


def test_low_bulk_ess_is_a_red_cell_and_a_warning(report):
    run_file, rep = report
    r = read_result(run_file)
    assert np.nanmin(r.loaded.ess_bulk_W) < WARN_MIN_ESS  # the short run has a low bulk ESS
    page = (rep / "report.html").read_text()
    assert "smallest bulk ESS" in page
    row = next(line for line in page.split("<tr>") if line.startswith("<td>2</td>"))
    cells = re.findall(r"<td( class='bad')?>([^<]*)</td>", row)
    bulk = cells[7]
    assert float(bulk[1]) < WARN_MIN_ESS and bulk[0], row
