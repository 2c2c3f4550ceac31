"""A real single-node Slurm cluster for tests: munged, slurmctld and slurmd.

Everything lives in a temporary directory; ``SLURM_CONF`` points the client
commands at it.  The daemons run in the foreground (``-D``) as children of
the test process and are stopped by their own pids.
"""

import os
import shutil
import socket
import subprocess
import time
from pathlib import Path

CONF = """ClusterName=mpiforce-test
SlurmctldHost={host}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
StateSaveLocation={d}/state
SlurmdSpoolDir={d}/spool
SlurmctldPidFile={d}/slurmctld.pid
SlurmdPidFile={d}/slurmd.pid
SlurmctldLogFile={d}/slurmctld.log
SlurmdLogFile={d}/slurmd.log
SlurmctldPort={port}
SlurmdPort={port2}
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
JobRequeue=1
NodeName={host} CPUs={cpus} State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
"""


def available() -> str | None:
    """None if a cluster can be started here, else the reason it cannot."""
    if os.geteuid() != 0:
        return "needs root (SlurmUser=root)"
    for exe in ("munged", "slurmctld", "slurmd", "sbatch", "scontrol", "scancel"):
        if shutil.which(exe) is None:
            return f"{exe} is not installed (apt-get install slurm-wlm munge)"
    if not Path("/etc/munge/munge.key").exists():
        return "no /etc/munge/munge.key"
    return None


class SlurmCluster:
    def __init__(self, directory: Path):
        self.dir = Path(directory)
        self.procs = []
        self.env = dict(os.environ, SLURM_CONF=str(self.dir / "slurm.conf"))

    def start(self):
        for sub in ("state", "spool"):
            (self.dir / sub).mkdir(parents=True, exist_ok=True)
        host = socket.gethostname()
        (self.dir / "slurm.conf").write_text(CONF.format(host=host, d=self.dir, port=16817, port2=16818,
                                                         cpus=os.cpu_count() or 2))
        munge_sock = Path("/run/munge")
        munge_sock.mkdir(parents=True, exist_ok=True)
        shutil.chown(munge_sock, "munge", "munge")
        if subprocess.run(["pgrep", "-x", "munged"], capture_output=True).returncode != 0:
            self._spawn(["munged", "-F", "--force"], "munged.out")
            time.sleep(0.5)
        self._spawn(["slurmctld", "-D", "-i"], "slurmctld.out")
        self._spawn(["slurmd", "-D"], "slurmd.out")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            out = subprocess.run(["sinfo", "-h", "-o", "%T"], env=self.env, capture_output=True, text=True)
            if out.returncode == 0 and out.stdout.strip() in ("idle", "mixed"):
                return self
            time.sleep(0.5)
        self.stop()
        raise RuntimeError("slurm did not come up: " + (self.dir / "slurmctld.log").read_text()[-2000:])

    def _spawn(self, cmd, log):
        fh = open(self.dir / log, "wb")
        self.procs.append(subprocess.Popen(cmd, env=self.env, stdout=fh, stderr=subprocess.STDOUT))

    def stop(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
        for p in reversed(self.procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.procs = []

    def run(self, *cmd, check=True):
        return subprocess.run(list(cmd), env=self.env, capture_output=True, text=True, check=check)

    def job_state(self, job):
        out = self.run("scontrol", "show", "job", str(job), check=False).stdout
        fields = dict(tok.split("=", 1) for tok in out.split() if "=" in tok)
        return fields

    def wait_for(self, job, states, timeout=300, release=True):
        """Wait until the job reaches one of ``states``; returns its fields.

        A requeued job is held by Slurm until a begin time about two minutes
        later; with ``release`` the test moves that begin time to 3 s from now
        (an administrator's ``scontrol update``), once per restart, so it does
        not sit idle.
        """
        deadline = time.monotonic() + timeout
        released = set()
        while time.monotonic() < deadline:
            f = self.job_state(job)
            if f.get("JobState") in states:
                return f
            restart = f.get("Restarts")
            if (release and f.get("JobState") == "PENDING" and f.get("Reason") == "BeginTime"
                    and restart not in released):
                # Not "now": slurmd refuses a launch whose credential dates from the same second as the
                # revocation of the requeued run's ("Job credential revoked", the job then FAILS).
                self.run("scontrol", "update", f"JobId={job}", "StartTime=now+3", check=False)
                released.add(restart)
            time.sleep(0.5)
        raise TimeoutError(f"job {job} did not reach {states}: {self.job_state(job)}")
