# Sourced by the Montezuma scripts after _venv.sh (from the repository root). glibc hands every
# large buffer torch frees back to the kernel and faults the next one in page by page; keeping
# freed memory in the heap made the CNN executor 1.24x faster here, same peak memory
# (scripts/malloc_check.py, docs/results/malloc.json). Set either variable to override.
export MALLOC_MMAP_THRESHOLD_="${MALLOC_MMAP_THRESHOLD_:-1073741824}"
export MALLOC_TRIM_THRESHOLD_="${MALLOC_TRIM_THRESHOLD_:-1073741824}"
