"""SSP co-simulation orchestration."""
import os
# FMUs loaded after numpy started OpenBLAS's worker threads made glibc abort at
# process exit ("corrupted double-linked list" while freeing those threads'
# thread-local storage; 4 runs in 12 with four different FMUs). hydroleg needs
# no threaded BLAS: keep OpenBLAS single-threaded unless the user chose.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

