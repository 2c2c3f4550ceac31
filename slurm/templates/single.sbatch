#!/bin/bash
# mpiforce {version}: one scene per job (or per array task), checkpointed on a signal
# before the wall time and requeued until the scene is done.  Rendered by `mpiforce slurm`; edit the scene, not this file.
#SBATCH --job-name={job_name}
#SBATCH --ntasks={ntasks}
#SBATCH --time={time}
{partition_line}#SBATCH --signal=B:USR1@{signal_seconds}
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --chdir={workdir}
#SBATCH --output={log}
{environment}
SCENES=({scenes})
OUTPUTS=({outputs})
TASK=${{SLURM_ARRAY_TASK_ID:-0}}
SCENE=${{SCENES[$TASK]}}
OUT=${{OUTPUTS[$TASK]}}

# Slurm signals this batch shell; pass the signal on to mpirun, which
# forwards it to every rank.  mpiforce then checkpoints and exits with 3.
child=""
forward() {{ [ -n "$child" ] && kill -USR1 "$child" 2>/dev/null; }}
trap forward USR1 TERM

echo "mpiforce: job ${{SLURM_JOB_ID:-?}} task $TASK (restart ${{SLURM_RESTART_COUNT:-0}}): $SCENE" >&2
{mpirun} -n "${{SLURM_NTASKS:-{ntasks}}}" {python} -m mpi4py -m mpiforce run "$SCENE" ${{OUT:+-o "$OUT"}} --resume &
child=$!
rc=0
wait "$child" || rc=$?
# A trapped signal interrupts `wait`; wait again until mpirun itself is done.
while kill -0 "$child" 2>/dev/null; do
    rc=0
    wait "$child" || rc=$?
done
if [ "$rc" -eq 3 ]; then
    echo "mpiforce: checkpointed; requeueing job ${{SLURM_JOB_ID}}" >&2
    scontrol requeue "${{SLURM_JOB_ID}}"
    exit 0
fi
exit "$rc"
