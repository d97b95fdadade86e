"""How a YADE script learns it runs under MPI (yade_scripts/parallel/launch.py; no MPI import)."""
from yade_scripts.parallel.launch import ranks_launched


def test_outside_mpiexec_a_process_is_one_rank():
    assert ranks_launched({}) == 1
    assert ranks_launched({"SLURM_NTASKS": "4"}) == 1      # an sbatch job of 4 tasks is not an MPI launch


def test_the_launchers_size_variables_are_read():
    assert ranks_launched({"OMPI_COMM_WORLD_SIZE": "3"}) == 3
    assert ranks_launched({"PMI_SIZE": "5"}) == 5
    assert ranks_launched({"PMIX_SIZE": "2", "OMPI_COMM_WORLD_SIZE": ""}) == 2


def test_a_garbled_size_is_ignored():
    assert ranks_launched({"OMPI_COMM_WORLD_SIZE": "three"}) == 1
