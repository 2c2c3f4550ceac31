#!/bin/bash
# mpiforce {version}: one scene per job (or per array task), checkpointed on a signal
# before the wall time and requeued until the scene is done.  Rendered by `mpiforce slurm`; edit the scene, not this file.
#SBATCH --job-name={job_name}
#SBATCH --ntasks={ntasks}
#SBATCH --time={time}
{options}#SBATCH --signal=B:USR1@{signal_seconds}
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --chdir={workdir}
#SBATCH --output={log}

# Open MPI: no 10-line notice in the log each time the run exits with status 3 (checkpointed).
export OMPI_MCA_orte_execute_quiet=1
{environment}{preamble}
SCENES=({scenes})
OUTPUTS=({outputs})
TASK=${{SLURM_ARRAY_TASK_ID:-0}}
SCENE=${{SCENES[$TASK]}}
OUT=${{OUTPUTS[$TASK]}}

if ! command -v {launcher} >/dev/null; then
    echo "mpiforce: error: {launcher} is not on PATH (load its module with 'mpiforce slurm --preamble')" >&2
    exit 2
fi

# Slurm signals this batch shell; pass the signal on to {launcher}, which
# forwards it to every rank.  mpiforce then checkpoints and exits with 3.
child=""
forward() {{ [ -n "$child" ] && kill -USR1 "$child" 2>/dev/null; }}
trap forward USR1 TERM

echo "mpiforce: job ${{SLURM_JOB_ID:-?}} task $TASK (restart ${{SLURM_RESTART_COUNT:-0}}): $SCENE" >&2
{launch} {python} -m mpi4py -m mpiforce run "$SCENE" ${{OUT:+-o "$OUT"}} --resume &
child=$!
rc=0
wait "$child" || rc=$?
# A trapped signal interrupts `wait`; wait again until {launcher} itself is done.
while kill -0 "$child" 2>/dev/null; do
    rc=0
    wait "$child" || rc=$?
done
if [ "$rc" -eq 3 ]; then
    # Checkpointed, not finished: requeue, or fail loudly (a partial result must not show as COMPLETED).
    if [ -z "${{SLURM_JOB_ID:-}}" ]; then
        echo "mpiforce: error: checkpointed, but this is not a Slurm job (no SLURM_JOB_ID) and cannot be requeued; the scene is not finished: run the script again (it resumes)" >&2
        exit 3
    fi
    echo "mpiforce: checkpointed; requeueing job ${{SLURM_JOB_ID}}" >&2
    requeue=0
    scontrol requeue "${{SLURM_JOB_ID}}" || requeue=$?
    if [ "$requeue" -ne 0 ]; then
        echo "mpiforce: error: 'scontrol requeue ${{SLURM_JOB_ID}}' failed (status $requeue); the scene is not finished (its checkpoint is kept): submit this script again (it resumes)" >&2
        exit 3
    fi
    exit 0
fi
if [ "$rc" -ne 0 ]; then
    echo "mpiforce: error: the run exited with status $rc" >&2
fi
exit "$rc"
