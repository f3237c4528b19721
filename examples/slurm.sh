#!/bin/bash
# One case over 4 MPI ranks with 2 threads each, on a Slurm cluster:  sbatch examples/slurm.sh
# (rigidsph installed with the mpi extra: pip install "rigidsph[mpi]"). A job requeued after
# its time limit continues from its checkpoint (--resume-if-exists; SIGTERM writes one).
#SBATCH --job-name=rigidsph
#SBATCH --ntasks=4
#SBATCH --cpus-per-task=2
#SBATCH --time=04:00:00
#SBATCH --signal=TERM@120
#SBATCH --requeue
set -euo pipefail
export NUMBA_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
# the MPICH wheel's launcher; with a cluster's own MPI build of mpi4py, `srun` instead
mpiexec -n "${SLURM_NTASKS:-4}" rigidsph run single_disk --out runs/single_disk_mpi \
    --threads "${SLURM_CPUS_PER_TASK:-1}" --resume-if-exists --quiet
