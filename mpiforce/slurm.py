"""Slurm batch scripts, rendered by one pure function (cli layer).

The template lives in ``slurm/templates/single.sbatch`` (reached from the
package as ``mpiforce/templates``).  One scene gives a plain job; several
give a job array with one scene per task.  The script runs the mpiforce of
the Python that rendered it, asks Slurm for ``USR1`` ``signal_seconds``
before the wall time, forwards it to mpirun (mpiforce checkpoints and exits
with status 3), and then requeues itself, until the scene is done.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

from .errors import SceneError

TEMPLATE = Path(__file__).parent / "templates" / "single.sbatch"
_TIME = re.compile(r"^(\d+-)?\d{1,3}:\d{2}:\d{2}$")


def render_sbatch(scenes, outputs=None, *, ntasks=1, time="01:00:00", partition=None, job_name="mpiforce",
                  workdir=".", python="python3", mpirun="mpirun", version="", signal_seconds=120,
                  run_as_root=False) -> str:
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
        Wall time, ``[D-]HH:MM:SS``.
    partition : str, optional
    job_name, workdir, python, mpirun, version : str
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
    if not _TIME.match(time):
        raise SceneError(f"slurm: --time must look like HH:MM:SS or D-HH:MM:SS, got {time!r}")
    header = "" if len(scenes) == 1 else f"#SBATCH --array=0-{len(scenes) - 1}\n"
    log = "mpiforce-%A_%a.log" if len(scenes) > 1 else "mpiforce-%j.log"
    environment = ""
    if run_as_root:
        environment = "export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1\n"
    text = TEMPLATE.read_text().format(
        version=version,
        job_name=shlex.quote(job_name),
        ntasks=ntasks,
        time=time,
        partition_line=(f"#SBATCH --partition={shlex.quote(partition)}\n" if partition else "") + header,
        signal_seconds=int(signal_seconds),
        workdir=shlex.quote(str(workdir)),
        log=log,
        environment=environment,
        scenes=" ".join(shlex.quote(s) for s in scenes),
        outputs=" ".join(shlex.quote(o) if o else '""' for o in outputs),
        mpirun=shlex.quote(mpirun),
        python=shlex.quote(python),
    )
    return text
