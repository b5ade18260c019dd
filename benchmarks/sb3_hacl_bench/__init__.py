"""The benchmark grid of the paper's Table 1 and ablations: cells, the Ray-backed runner, the report."""

from sb3_hacl_bench.cells import FLAT_METHODS, HACL_METHODS, METHODS, Cell, run_cell
from sb3_hacl_bench.grid import make_cells, pending_cells, run_grid
from sb3_hacl_bench.report import write_report
from sb3_hacl_bench.tasks import TASKS

__all__ = [
    "FLAT_METHODS",
    "HACL_METHODS",
    "METHODS",
    "TASKS",
    "Cell",
    "make_cells",
    "pending_cells",
    "run_cell",
    "run_grid",
    "write_report",
]
