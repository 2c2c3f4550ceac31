"""The command line's grammar: its commands and arguments, their help and examples (``mpiforce -h``).

Dependency rule: ``mpiforce.errors`` and ``mpiforce.version`` only; :mod:`mpiforce.cli` runs the commands.
"""

from __future__ import annotations

import argparse

from .errors import SceneError


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise SceneError(message)


def _parser():
    p = _Parser(prog="mpiforce", description="Sample force network ensembles; get G(x, z) with error bars.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="sample a scene and write its HDF5 output")
    r.add_argument("scene")
    r.add_argument("-o", "--output", help="output file (default: the scene's output.path)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    r.add_argument("--force", action="store_true",
                   help="replace an existing output file; discard a checkpoint (also one of another scene)")
    r.add_argument("--resume", action="store_true",
                   help="continue from the checkpoint beside the output (a finished output is left as it is); "
                        "with a larger sampler.sweeps, a smaller target_G_err or a larger max_sweeps, extend the run")
    r.add_argument("--require-converged", action="store_true",
                   help="exit with status 4 if the run ends NOT converged (its last line says why)")
    e = sub.add_parser("export", help="write the loaded ensemble's polytope as .npz")
    e.add_argument("scene")
    e.add_argument("-o", "--output")
    e.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    e.add_argument("--sparse", action="store_true", help="A, C and D as CSR parts (NAME_data, NAME_indices, "
                   "NAME_indptr, NAME_shape); C also dense while L M d <= 5e7")
    e.add_argument("--force", action="store_true", help="replace an existing output file")
    sl = sub.add_parser("slurm", help="print an sbatch script that runs the scenes to the end")
    sl.add_argument("scenes", nargs="+")
    sl.add_argument("--ntasks", type=int, default=1)
    sl.add_argument("--time", default="01:00:00")
    sl.add_argument("--partition")
    sl.add_argument("--account")
    sl.add_argument("--mem")
    sl.add_argument("--nodes")
    sl.add_argument("--launcher", choices=("mpirun", "srun"), default="mpirun")
    sl.add_argument("--preamble", action="append", default=[], metavar="LINE")
    sl.add_argument("-o", "--output", help="output file (one scene only)")
    ea = sub.add_parser("export-arviz", help="write the stored traces as an arviz InferenceData (netCDF)")
    ea.add_argument("run")
    ea.add_argument("-o", "--output")
    ea.add_argument("--force", action="store_true", help="replace an existing output file")
    rep = sub.add_parser("report", help="summary and figures of a run file")
    rep.add_argument("run")
    rep.add_argument("-o", "--output", help="directory for the report (default: RUN_report/)")
    rep.add_argument("--qmodel", action="store_true", help="draw the q-model's mean response beside G")
    rep.add_argument("--force", action="store_true", help="replace the files of an earlier report")
    return with_help(p)


# Help for the arguments that have none where they are added (by (command, dest), then by dest), and examples.
ARGUMENT_HELP = {
    ("export", "output"): "the .npz file to write (default: the scene's output.path with .npz for .h5)",
    ("export-arviz", "output"): "the netCDF file to write, which arviz.from_netcdf reads (default: RUN with .nc "
                                "for .h5)",
    "scene": "the scene file (TOML; every key and its default: docs/reference.md)",
    "scenes": "one or more scene files; several give a job array, one scene per task",
    "run": "a run file written by 'mpiforce run' (HDF5)",
    "output": "output file",
    "set": "override one scene key, the value in TOML (repeatable), e.g. sampler.sweeps=500",
    "ntasks": "MPI ranks of the job (default: 1)",
    "time": "wall time HH:MM:SS or D-HH:MM:SS (default: 01:00:00, at least 00:05:00); the job checkpoints "
            "120 s before it and is requeued",
    "partition": "Slurm partition (default: the cluster's)",
    "account": "Slurm account to charge (default: the cluster's)",
    "mem": "memory per node, as 4G (default: the cluster's)",
    "nodes": "nodes of the job, a count or MIN-MAX (default: Slurm's choice)",
    "launcher": "what starts the ranks, found on the job's PATH: mpirun -n NTASKS (default) or srun",
    "preamble": "a shell line run before the launcher, e.g. 'module load openmpi' (repeatable; a failing line "
                "ends the job with a log line)",
}
EXAMPLES = {
    "run": ["mpiforce run scenes/small.toml",
            "mpiforce run scenes/small.toml -o runs/test.h5 --set sampler.sweeps=500 --force",
            "mpirun -n 2 python -m mpi4py -m mpiforce run scenes/small.toml",
            "mpiforce run scenes/small.toml --resume     # after a signal (exit status 3)",
            "mpiforce run scenes/small.toml --resume --set sampler.sweeps=100000   # extend a finished run"],
    "export": ["mpiforce export scenes/small.toml -o poly.npz",
               "mpiforce export scenes/small.toml -o ref.npz --set load.overload=0 --sparse"],
    "export-arviz": ["mpiforce export-arviz runs/hex-L6-F10.h5 -o traces.nc"],
    "report": ["mpiforce report runs/hex-L6-F10.h5", "mpiforce report runs/hex-L6-F10.h5 -o report/ --qmodel"],
    "slurm": ["mpiforce slurm scenes/small.toml --ntasks 4 --time 02:00:00 > job.sh && sbatch job.sh",
              "mpiforce slurm scenes/*.toml --ntasks 2 > array.sh",
              "mpiforce slurm scenes/small.toml --launcher srun --account proj --mem 4G "
              "--preamble 'module load openmpi' > job.sh"],
}


def with_help(parser):
    """Add ``--version``, fill in missing help from :data:`ARGUMENT_HELP`; :data:`EXAMPLES` under each command."""
    from .version import __version__
    parser.add_argument("--version", action="version", version=f"mpiforce {__version__}")
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = ("examples:\n" + "\n".join(f"  {lines[0]}" for lines in EXAMPLES.values())
                     + "\n\n'mpiforce COMMAND -h' explains one command. Exit status: 0 done, 2 user error, "
                       "3 stopped by a signal (checkpointed; run again with --resume), 4 NOT converged "
                       "(with --require-converged).")
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    sub.help = sub.help or "what to do; 'mpiforce COMMAND -h' explains one"
    for name, command in sub.choices.items():
        command.formatter_class = argparse.RawDescriptionHelpFormatter
        command.epilog = "examples:\n" + "\n".join(f"  {line}" for line in EXAMPLES.get(name, []))
        for action in command._actions:
            if action.help is None:
                action.help = ARGUMENT_HELP.get((name, action.dest), ARGUMENT_HELP.get(action.dest))
    return parser
