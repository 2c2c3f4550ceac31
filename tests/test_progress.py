"""What a run shows while it runs: start-up stages, one display over all ranks' chains, a target's precision."""

import io
import re
import subprocess

import pytest
from conftest import scene_text
from helpers import mpi_env, mpirun, needs_mpirun
from tqdm import tqdm

from mpiforce import load_scene, run_scene

SAMPLER = dict(chains=2, sweeps=300, burn_in=50, seed=4, baseline="sampled")


class Terminal(io.StringIO):
    """A stream that says it is a terminal (tqdm then redraws one line in place)."""

    def isatty(self):
        return True


@pytest.fixture
def run(tmp_path, comm, write_scene, monkeypatch):
    def go(stream, every="0.000001", resume=False, should_stop=None, **sampler):
        monkeypatch.setenv("MPIFORCE_PROGRESS_EVERY", every)
        path = write_scene(packing={"layers": 3}, sampler={**SAMPLER, **sampler})
        run_scene(load_scene(path), comm, out_path=tmp_path / "o.h5", force=not resume, resume=resume,
                  stream=stream, should_stop=should_stop)
        return stream.getvalue() if stream is not None else None
    return go


def test_a_resumed_run_starts_where_it_stopped_and_rates_only_the_new_sweeps(run):
    calls = iter(range(10 ** 6))
    run(io.StringIO(), should_stop=lambda: next(calls) >= 8)  # stopped by a "signal" after 8 blocks
    progress = sampling_lines(run(io.StringIO(), resume=True))
    first = int(progress[0].split(":")[2].split("%")[0])
    assert 0 < first < 100 and progress[0].split("[")[1].startswith("00:00 elapsed, ETA ?, ? sweeps/s")
    assert progress[-1].startswith("mpiforce: sampling: 100%")


def sampling_lines(text):
    return [line for line in text.splitlines() if line.startswith("mpiforce: sampling:")]


def test_a_log_shows_the_stages_then_lines_up_to_the_whole_run(run, tmp_path):
    text = run(io.StringIO())
    lines = text.splitlines()
    assert re.match(r"mpiforce: building the model \(hexagonal L = 3, M = 7\) \.\.\. \d+\.\d s$", lines[0])
    assert re.match(r"mpiforce: placing the chains at their dispersed starts .* \.\.\. \d+\.\d s$", lines[1])
    assert re.match(r"mpiforce: compiling the kernels .* \.\.\. \d+\.\d s$", lines[2])
    progress = sampling_lines(text)
    total = tqdm.format_sizeof(2 * 2 * (300 + 50))  # both ensembles, burn-in included
    assert progress[0].startswith("mpiforce: sampling:   0%") and "past burn-in: 0/4 chains" in progress[0]
    assert progress[-1].startswith(f"mpiforce: sampling: 100% {total}/{total} sweeps of all chains")
    assert "recording" in progress[-1] and "sweeps/s" in progress[-1] and "ETA" in progress[-1]
    after = lines[lines.index(progress[-1]) + 1:]
    assert [line.split(" ...")[0] for line in after] == ["mpiforce: pooling the chains and their diagnostics",
                                                         f"mpiforce: writing {tmp_path / 'o.h5'}"]
    percents = [int(line.split(":")[2].split("%")[0]) for line in progress]
    assert percents == sorted(percents)
    assert "\r" not in text and len(progress) == len(set(progress))  # no line printed twice


def test_a_stage_shows_its_time_and_a_failed_one_nothing():
    """In a log a start-up stage is one line, written once sampling starts; one that fails shows nothing."""
    from mpi4py import MPI

    from mpiforce.run.progress import RunProgress
    stream = io.StringIO()
    progress = RunProgress(MPI.COMM_SELF, stream)
    with progress.stage("building the model"):
        pass
    assert stream.getvalue() == ""  # an error before sampling would stay the only line
    progress.start([], 0, 0)
    assert re.fullmatch(r"mpiforce: building the model \.\.\. \d+\.\d s\n", stream.getvalue())
    stream = io.StringIO()
    with pytest.raises(OSError):
        with RunProgress(MPI.COMM_SELF, stream).stage("writing o.h5"):
            raise OSError("disk full")
    assert stream.getvalue() == ""


def test_a_log_at_the_default_interval_prints_the_first_and_the_last_line_only(run):
    progress = sampling_lines(run(io.StringIO(), every=""))  # 10 s, far longer than this run
    assert len(progress) == 2 and progress[-1].startswith("mpiforce: sampling: 100%")


def test_the_default_stream_is_stderr_at_the_time_of_the_call(run, monkeypatch):
    terminal = Terminal()
    monkeypatch.setattr("sys.stderr", terminal)
    run(None)  # run_scene's stream=None
    assert "\r" in terminal.getvalue() and "100%|" in terminal.getvalue()


def test_a_terminal_gets_one_line_redrawn_in_place(run):
    text = run(Terminal())
    after = text.split("compiling the kernels", 1)[1].split("\n", 1)[1]
    bar = after[:after.index("\n")]  # up to the first newline: the whole display
    frames = [f for f in bar.split("\r") if f]
    assert len(frames) >= 2 and all(f.startswith("mpiforce: sampling:") for f in frames)
    assert "100%|" in frames[-1] and "sweeps/s" in frames[-1]


def test_a_target_run_shows_its_precision_against_the_target(run):
    text = run(io.StringIO(), sweeps=200, target_G_err=1e-6, max_sweeps=400)
    assert re.search(r"mpiforce: round 1 at 200 sweeps: worst G_err \S+ \(target 1e-06\)", text)
    after_round = sampling_lines(text.split("round 1 at 200 sweeps", 1)[1])
    assert after_round and all(re.search(r"round 1: G_err \S+ > 1e-06", line) for line in after_round[:-1])
    total = tqdm.format_sizeof(2 * 2 * (400 + 50))  # out of reach: the total is the cap
    assert f"/{total} sweeps" in after_round[-1] and "100%" in after_round[-1]
    tail = text.split(after_round[-1], 1)[1]
    assert re.search(r"^mpiforce: max_sweeps reached: worst G_err \S+ \(target 1e-06\)", tail, re.M)


@pytest.mark.slow
def test_a_target_run_that_reaches_its_target_says_so_and_never_goes_back(run):
    text = run(io.StringIO(), sweeps=100, target_G_err=0.2, max_sweeps=2000)
    lines = text.splitlines()
    reached = [line for line in lines if line.startswith("mpiforce: target reached: worst G_err")]
    assert len(reached) == 1 and "after round" in reached[0]
    progress = sampling_lines(text)
    percents = [int(line.split(":")[2].split("%")[0]) for line in progress]
    totals = [line.split("/")[1].split(" ")[0] for line in progress]
    assert percents == sorted(percents) and progress[-1].startswith("mpiforce: sampling: 100%")
    sizes = [float(t.rstrip("k")) * (1000 if t.endswith("k") else 1) for t in totals]
    assert sizes[:-1] == sorted(sizes[:-1])  # the total is re-aimed only upwards until the end completes it


@pytest.mark.parametrize("postfix", ["round 3: G_err 0.0123 > 0.005", "round 12: G_err 1.23e-05 > 1e-05",
                                     "past burn-in: 3/16 chains"])
def test_the_terminal_bar_is_readable_at_80_columns(postfix):
    """At 80 columns the bar keeps at least 10 columns and the whole round and G_err against the target."""
    from mpiforce.run.progress import MIN_BAR, bar_format
    bar = tqdm(total=2_700_000, initial=1_200_000, file=io.StringIO(), desc="mpiforce: sampling", unit=" sweeps",
               unit_scale=True, ncols=80)
    bar.set_postfix_str(postfix, refresh=False)
    fields = {**bar.format_dict, "elapsed": 12.0, "rate": 1.2e5}
    fmt = bar_format(fields, 80)
    line = tqdm.format_meter(**{**fields, "bar_format": fmt, "ncols": 80})
    bar.close()
    assert len(line) <= 80 and line.endswith(postfix) and "ETA" in line and "44%" in line
    assert line.count("█") + line.count(" ") >= 0 and len(line.split("|")[1]) >= MIN_BAR
    wide = tqdm.format_meter(**{**fields, "bar_format": bar_format(fields, 200), "ncols": 200})
    assert "sweeps/s" in wide and "1.20M/2.70M" in wide  # a wide terminal keeps everything
    # Negative control: tqdm's default layout at 80 columns cuts the postfix or leaves no bar.
    default = tqdm.format_meter(**{**fields, "bar_format": None, "ncols": 80, "prefix": "mpiforce: sampling"})
    assert not default.endswith(postfix + "]") or len(default.split("|")[1]) < MIN_BAR


@pytest.mark.e2e
@needs_mpirun
def test_under_mpirun_rank_0_shows_every_ranks_chains(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(scene_text("p", packing={"kind": "hexagonal", "layers": 3}, load={"overload": 2.0},
                                sampler={**SAMPLER, "chains": 3}))
    env = {**mpi_env(), "MPIFORCE_PROGRESS_EVERY": "0.000001"}
    proc = subprocess.run(mpirun(2, "-m", "mpiforce", "run", scene, "-o", tmp_path / "o.h5"), env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    progress = sampling_lines(proc.stderr)
    total = tqdm.format_sizeof(2 * 3 * (300 + 50))  # rank 0 runs 2 of the 3 chains of each ensemble
    assert progress[-1].startswith(f"mpiforce: sampling: 100% {total}/{total}"), progress[-1]
    assert "past burn-in: 0/6 chains" in progress[0]
    assert proc.stderr.count("building the model") == 1  # rank 0 alone speaks
