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
from helpers import finished_run
from mpiforce import load_scene, read_result, run_scene
from mpiforce.analysis.criteria import WARN_MIN_ESS
from mpiforce.analysis.report import report_figures, write_report

pytestmark = [pytest.mark.report, pytest.mark.slow]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """A short run (so it has warnings) and its report: ``(run file, report folder)``."""
    tmp = tmp_path_factory.mktemp("report")
    finished_run(tmp, scene_text("report-test", packing={"kind": "hexagonal", "layers": 4}, load={"overload": 5.0},
                                 sampler=dict(chains=2, sweeps=600, burn_in=50, seed=3, trace_draws=64)), "o.h5")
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


@pytest.mark.e2e
def test_report_html_in_a_real_browser_every_image_decodes_and_the_table_is_there(report, tmp_path):
    _, rep = report
    page = (rep / "report.html").read_text()
    seen = in_browser(page, tmp_path)
    names = [name for name, _, _ in seen["images"]]
    assert names == ["G_profiles", "G_map", "G_err_map", "broadening", "convergence_maps", "traces_and_ranks",
                     "autocorrelation"]
    assert all(w > 500 and h > 300 for _, w, h in seen["images"]), seen["images"]
    assert seen["rows"] == 4 and seen["bad"] > 0 and seen["title"] == "mpiforce report: report-test"


@pytest.mark.e2e
def test_the_browser_check_sees_a_broken_image(report, tmp_path):
    """Negative control: one image's data damaged, the browser cannot decode it."""
    _, rep = report
    page = (rep / "report.html").read_text()
    start = page.index("data:image/png;base64,") + len("data:image/png;base64,")
    broken = page[:start] + "AAAA" + page[start + 200:]
    seen = in_browser(broken, tmp_path)
    assert seen["images"][0][1] == 0 and all(w > 0 for _, w, _ in seen["images"][1:])


@pytest.mark.e2e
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


def test_an_unconverged_run_says_so_in_the_summary_the_banner_and_every_figure(report):
    """The verdict heads the report; every figure of an unconverged run carries the mark; the maps' scales are fixed."""
    from mpiforce.analysis.report import ESS_SCALE, RHAT_SCALE
    from mpiforce.analysis.verdict import run_verdict
    run_file, rep = report
    r = read_result(run_file)
    assert not run_verdict(r).converged
    assert re.search(r"^\s+verdict: NOT converged: worst R-hat \S+ at z = \d, x = [-+]\d", (rep / "summary.txt")
                     .read_text(), re.M)
    assert "<div class='warn' id='verdict'><b>NOT converged" in (rep / "report.html").read_text()
    figures, _ = report_figures(r)
    for name, _, fig in figures:
        texts = [t.get_text() for t in fig.texts]
        assert "NOT CONVERGED" in texts and any(t.startswith("NOT converged: ") for t in texts), name
    maps = dict((n, f) for n, _, f in figures)["convergence_maps"]
    bars = [ax for ax in maps.axes if ax.get_label() == "<colorbar>"]
    limits = sorted(round(line.get_ydata()[0], 6) for ax in bars for line in ax.lines)
    assert limits == [1.01, 1.01, 100.0, 400.0]
    scales = sorted({tuple(round(v, 6) for v in ax.get_ylim()) for ax in bars})
    assert scales == sorted({RHAT_SCALE, ESS_SCALE})


def test_a_converged_run_has_no_mark(tmp_path):
    """Negative control: a converged run (rectangular, long enough) has the green verdict and clean figures;
    its report explains why z = 2 has zero error."""
    from mpi4py import MPI

    from mpiforce.analysis.verdict import run_verdict
    path = tmp_path / "s.toml"
    path.write_text(scene_text("conv", packing={"kind": "rectangular", "layers": 3, "mu": 0.3}, load={"overload": 2.0},
                               sampler=dict(chains=4, sweeps=5000, burn_in=500, seed=3)))
    run_scene(load_scene(path), MPI.COMM_SELF, out_path=tmp_path / "o.h5")
    r = read_result(tmp_path / "o.h5")
    assert run_verdict(r).converged, run_verdict(r)
    text, _ = write_report(tmp_path / "o.h5", tmp_path / "rep")
    assert re.search(r"^\s+verdict: converged \(every R-hat <= 1.01, bulk ESS >= 400\)", text, re.M)
    assert "z = 2 is exact (G = 0.5" in " ".join(text.split())
    np.testing.assert_array_equal(r.G_err[1], 0.0)
    assert np.count_nonzero(r.G[1] == 0.5) == 2
    figures, _ = report_figures(r)
    marked = any("NOT CONVERGED" in [t.get_text() for t in fig.texts] for _, _, fig in figures)
    assert not marked
