"""Slurm batch scripts, rendered by one pure function (cli layer).

The template is package data, ``mpiforce/templates/single.sbatch``, read
through :mod:`importlib.resources` (so a wheel carries it).  One scene gives
a plain job; several give a job array with one scene per task.  The script
runs the mpiforce of the Python that rendered it, asks Slurm for ``USR1``
``signal_seconds`` before the wall time, forwards it to the launcher
(``mpirun`` or ``srun``, found on the job's ``PATH`` after the preamble's
module loads), which forwards it to every rank; mpiforce checkpoints and
exits with status 3, and the script requeues itself, until the scene is
done.  A requeue that fails ends the job with status 3 and a log line, so a
partial result never shows as ``COMPLETED``.
"""

from __future__ import annotations

import re
import shlex
from importlib import resources

from .errors import SceneError

LAUNCHERS = ("mpirun", "srun")
# The least sampling time a job must have before its checkpoint signal: start-up and compilation
# take tens of seconds, and a job that checkpoints before it has sampled would requeue forever.
MIN_RUN_SECONDS = 180
_TIME = re.compile(r"^(?:(\d+)-)?(\d{1,3}):(\d{2}):(\d{2})$")
_MEM = re.compile(r"^\d+[KMGT]?$")
_NODES = re.compile(r"^[1-9]\d*(-[1-9]\d*)?$")
_NAME = re.compile(r"^[^\s'\"\\#]+$")


def template_text() -> str:
    """The sbatch template, from the package's data."""
    return resources.files("mpiforce").joinpath("templates", "single.sbatch").read_text()


def wall_seconds(time: str) -> int:
    """Seconds in a Slurm wall time ``[D-]HH:MM:SS``; a :class:`SceneError` for another form."""
    m = _TIME.match(time)
    if not m or int(m[3]) > 59 or int(m[4]) > 59:
        raise SceneError(f"slurm: --time must look like HH:MM:SS or D-HH:MM:SS, got {time!r}")
    days, hours, minutes, seconds = (int(g or 0) for g in m.groups())
    return ((days * 24 + hours) * 60 + minutes) * 60 + seconds


def _clock(seconds: int) -> str:
    return f"{seconds // 3600:02d}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def render_sbatch(scenes, outputs=None, *, ntasks=1, time="01:00:00", partition=None, account=None, mem=None,
                  nodes=None, preamble=(), launcher="mpirun", job_name="mpiforce", workdir=".", python="python3",
                  version="", signal_seconds=120, run_as_root=False) -> str:
    """The text of an sbatch script for ``scenes``.

    Parameters
    ----------
    scenes : list of str
        Scene files (absolute paths are safest); more than one gives a job array.
    outputs : list of str, optional
        Output file of each scene; empty strings use the scene's ``output.path``.
    ntasks : int
        MPI ranks per scene.
    time : str
        Wall time, ``[D-]HH:MM:SS``; at least ``signal_seconds + MIN_RUN_SECONDS``.
    partition, account : str, optional
        Passed to ``#SBATCH --partition`` and ``--account``.
    mem : str, optional
        Memory per node, ``#SBATCH --mem`` (an integer with an optional ``K``, ``M``, ``G`` or ``T``).
    nodes : int or str, optional
        ``#SBATCH --nodes``: a count, or ``MIN-MAX``.
    preamble : sequence of str
        Shell lines run before the launcher (``module load openmpi``), one command each; a line that
        fails ends the job with status 2 and a log line naming it.
    launcher : {"mpirun", "srun"}
        What starts the ranks; taken from the job's ``PATH`` (after the preamble), never a fixed path.
    job_name, workdir, python, version : str
        Written into the script as they are (quoted).
    signal_seconds : int
        Seconds before the wall time at which Slurm sends ``USR1``.
    run_as_root : bool
        Add Open MPI's variables that allow mpirun as root.

    Returns
    -------
    str
    """
    scenes = [str(s) for s in scenes]
    if not scenes:
        raise SceneError("slurm: give at least one scene")
    outputs = [""] * len(scenes) if outputs is None else [str(o) for o in outputs]
    if len(outputs) != len(scenes):
        raise SceneError("slurm: one output per scene")
    if not isinstance(ntasks, int) or ntasks < 1:
        raise SceneError(f"slurm: --ntasks must be a positive integer, got {ntasks!r}")
    if launcher not in LAUNCHERS:
        raise SceneError(f"slurm: --launcher must be one of {', '.join(LAUNCHERS)}, got {launcher!r}")
    if not isinstance(signal_seconds, int) or signal_seconds < 1:
        raise SceneError(f"slurm: the signal margin must be a positive number of seconds, got {signal_seconds!r}")
    need = signal_seconds + MIN_RUN_SECONDS
    if wall_seconds(time) < need:
        raise SceneError(f"slurm: --time {time} is too short: the job checkpoints {signal_seconds} s before its end "
                         f"and must sample {MIN_RUN_SECONDS} s before that, or it would requeue forever; "
                         f"give --time {_clock(need)} or more")
    options = []
    for flag, value in (("partition", partition), ("account", account)):
        if value is not None:
            if not _NAME.match(str(value)):
                raise SceneError(f"slurm: --{flag} must be one word without quotes, got {value!r}")
            options.append(f"#SBATCH --{flag}={value}\n")
    if mem is not None:
        if not _MEM.match(str(mem)):
            raise SceneError(f"slurm: --mem must be an integer with an optional K, M, G or T (as 4G), got {mem!r}")
        options.append(f"#SBATCH --mem={mem}\n")
    if nodes is not None:
        if not _NODES.match(str(nodes)):
            raise SceneError(f"slurm: --nodes must be a positive count or MIN-MAX, got {nodes!r}")
        options.append(f"#SBATCH --nodes={nodes}\n")
    if len(scenes) > 1:
        options.append(f"#SBATCH --array=0-{len(scenes) - 1}\n")
    lines = []
    for line in preamble:
        line = str(line).strip()
        if not line or any(ord(ch) < 32 for ch in line):
            raise SceneError(f"slurm: a --preamble line must be one non-empty line, got {line!r}")
        lines.append(f"{line} || {{ echo 'mpiforce: error: this preamble line failed:' {shlex.quote(line)} >&2; "
                     "exit 2; }\n")
    preamble_text = ("# Set-up (--preamble), each line checked:\n" + "".join(lines)) if lines else ""
    log = "mpiforce-%A_%a.log" if len(scenes) > 1 else "mpiforce-%j.log"
    environment = ""
    if run_as_root:
        environment = "export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1\n"
    launch = f'mpirun -n "${{SLURM_NTASKS:-{ntasks}}}"' if launcher == "mpirun" else "srun"
    return template_text().format(
        version=version,
        job_name=shlex.quote(job_name),
        ntasks=ntasks,
        time=time,
        options="".join(options),
        signal_seconds=signal_seconds,
        workdir=shlex.quote(str(workdir)),
        log=log,
        environment=environment,
        preamble=preamble_text,
        scenes=" ".join(shlex.quote(s) for s in scenes),
        outputs=" ".join(shlex.quote(o) if o else '""' for o in outputs),
        launcher=launcher,
        launch=launch,
        python=shlex.quote(python),
    )
