"""A one-node SLURM cluster on this machine, from Debian's slurm-wlm and munge (for the cluster test).

``LocalSlurm(folder).start()`` writes a slurm.conf (this host, its cores, one partition,
every state and log file under ``folder``), makes sure munged runs, starts slurmctld and
slurmd, and waits until ``sinfo`` shows the node idle.  ``env`` points the clients (sbatch,
squeue, scancel) at it with SLURM_CONF.  ``stop()`` ends the daemons it started by the pids
in their pid files.  Needs root (munge's key, the daemons' users); the Makefile installs the
packages.  Every failure raises with the daemon's log, never skips.
"""
from __future__ import annotations

import os
import shutil
import socket
import subprocess
import time


class SlurmUnavailable(RuntimeError):
    pass


def _pid(path: str) -> int | None:
    try:
        with open(path) as fh:
            return int(fh.read().strip())
    except (OSError, ValueError):
        return None


def _alive(pid: int | None) -> bool:
    if not pid:
        return False
    try:
        os.kill(pid, 0)
        return True
    except OSError:
        return False


class LocalSlurm:
    def __init__(self, folder: str, cpus: int | None = None):
        self.folder = os.path.abspath(folder)
        self.host = socket.gethostname().split(".")[0]
        self.cpus = cpus or os.cpu_count() or 1
        self.conf = os.path.join(self.folder, "slurm.conf")
        self.env = dict(os.environ, SLURM_CONF=self.conf)
        self.started_munge = False
        self.start_seconds = float("nan")

    def _log(self, name: str) -> str:
        try:
            with open(os.path.join(self.folder, name)) as fh:
                return fh.read()[-3000:]
        except OSError:
            return "(no log)"

    def write_conf(self) -> None:
        f = self.folder
        for sub in ("state", "spool"):
            os.makedirs(os.path.join(f, sub), exist_ok=True)
        mem = 20000
        lines = ["ClusterName=silo", f"SlurmctldHost={self.host}", "SlurmUser=root", "SlurmdUser=root",
                 "AuthType=auth/munge", "ProctrackType=proctrack/linuxproc", "TaskPlugin=task/none",
                 "JobAcctGatherType=jobacct_gather/none", "SelectType=select/cons_tres",
                 "SelectTypeParameters=CR_Core", "ReturnToService=2", "MpiDefault=none", "KillWait=20",
                 "SlurmctldPort=26817", "SlurmdPort=26818",
                 f"StateSaveLocation={f}/state", f"SlurmdSpoolDir={f}/spool",
                 f"SlurmctldPidFile={f}/slurmctld.pid", f"SlurmdPidFile={f}/slurmd.pid",
                 f"SlurmctldLogFile={f}/slurmctld.log", f"SlurmdLogFile={f}/slurmd.log",
                 f"NodeName={self.host} CPUs={self.cpus} RealMemory={mem} State=UNKNOWN",
                 f"PartitionName=local Nodes={self.host} Default=YES MaxTime=INFINITE State=UP"]
        with open(self.conf, "w") as fh:
            fh.write("\n".join(lines) + "\n")

    def _munge(self) -> None:
        ok = subprocess.run("munge -n | unmunge", shell=True, capture_output=True, text=True)
        if ok.returncode == 0 and "Success" in ok.stdout:
            return
        key = "/etc/munge/munge.key"
        if not os.path.exists(key):
            os.makedirs("/etc/munge", exist_ok=True)
            with open(key, "wb") as fh:
                fh.write(os.urandom(1024))
        shutil.chown(key, "munge", "munge")
        os.chmod(key, 0o400)
        os.makedirs("/run/munge", exist_ok=True)
        shutil.chown("/run/munge", "munge", "munge")
        subprocess.run(["munged", "--force"], capture_output=True, text=True)
        self.started_munge = True
        for _ in range(50):
            ok = subprocess.run("munge -n | unmunge", shell=True, capture_output=True, text=True)
            if ok.returncode == 0 and "Success" in ok.stdout:
                return
            time.sleep(0.2)
        raise SlurmUnavailable(f"munge does not authenticate: {ok.stdout} {ok.stderr}")

    def start(self, timeout: float = 60.0) -> "LocalSlurm":
        t0 = time.time()
        for exe in ("slurmctld", "slurmd", "munged", "sbatch", "squeue", "sinfo", "scancel"):
            if shutil.which(exe) is None:
                raise SlurmUnavailable(f"{exe} is not on PATH: install Debian's slurm-wlm and munge (make cluster-deps)")
        os.makedirs(self.folder, exist_ok=True)
        self.write_conf()
        self._munge()
        for daemon in ("slurmctld", "slurmd"):
            proc = subprocess.run([daemon, "-f", self.conf], capture_output=True, text=True, env=self.env)
            if proc.returncode != 0:
                raise SlurmUnavailable(f"{daemon} did not start (rc {proc.returncode}): {proc.stderr}\n"
                                       f"{self._log(daemon + '.log')}")
            if daemon == "slurmctld":
                time.sleep(1.0)
        while time.time() - t0 < timeout:
            out = subprocess.run(["sinfo", "-h", "-o", "%t"], capture_output=True, text=True, env=self.env).stdout
            if out.strip() in ("idle", "mix", "alloc"):
                self.start_seconds = time.time() - t0
                return self
            time.sleep(0.5)
        self.stop()
        raise SlurmUnavailable(f"the node is not idle after {timeout:g} s (sinfo: {out.strip()!r})\n"
                               f"slurmctld: {self._log('slurmctld.log')}\nslurmd: {self._log('slurmd.log')}")

    def stop(self) -> None:
        for daemon in ("slurmd", "slurmctld"):
            pid = _pid(os.path.join(self.folder, f"{daemon}.pid"))
            if _alive(pid):
                os.kill(pid, 15)
                for _ in range(50):
                    if not _alive(pid):
                        break
                    time.sleep(0.1)

    def run(self, *cmd: str) -> subprocess.CompletedProcess:
        return subprocess.run(list(cmd), capture_output=True, text=True, env=self.env)
