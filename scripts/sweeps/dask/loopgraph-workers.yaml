# Dask configuration for workers of `loopgraph sweep --scheduler` (README): one BLAS thread, and
# without the nanny's MALLOC_TRIM_THRESHOLD_=65536 (it made a cell cost 1.5x the CPU time; see
# docs/benchmarks/sweep.md). Use: DASK_CONFIG=scripts/sweeps/dask dask worker tcp://HOST:8786 --nthreads 1
distributed:
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: null
      OMP_NUM_THREADS: 1
      OPENBLAS_NUM_THREADS: 1
      MKL_NUM_THREADS: 1
