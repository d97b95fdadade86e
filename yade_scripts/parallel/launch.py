"""How this process was launched (standard library only: importing yade.mpy would start MPI)."""
import os

#: environment variables by which MPI launchers (OpenMPI, MPICH and srun via PMI, PMIx) give the job's size
SIZE_VARIABLES = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE")


def ranks_launched(environ=os.environ) -> int:
    """The number of MPI ranks this process was started among (1 outside an MPI launcher)."""
    for k in SIZE_VARIABLES:
        if environ.get(k, "").isdigit():
            return int(environ[k])
    return 1
