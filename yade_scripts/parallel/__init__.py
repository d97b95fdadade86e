"""Run modes beyond one process: the discharge on YADE's MPI domain decomposition (``mpi_run``)."""
