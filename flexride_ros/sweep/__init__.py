"""Design studies: parameter sweeps of the ride model on Dask, results in Parquet.

A sweep spec (YAML, :mod:`.spec`) names parameter ranges (grid or Latin hypercube) over
solver keys, road classes, speeds and road seeds, a method (``spectral`` or ``time``) and
metrics (:mod:`.metrics`). :func:`run_sweep` (:mod:`.execute`) evaluates the cases on a
``dask.distributed`` cluster (or in-process) and appends one row per case to a Parquet
file (:mod:`.store`), skipping the cases already there. :mod:`.plot` draws the comfort /
suspension-travel Pareto front or a heat map.

Only the solver is imported here; Dask, pyarrow and matplotlib are imported when used.
"""

from .execute import run_sweep
from .metrics import METRICS, evaluate_case, evaluate_cases
from .spec import Case, SpecError, SweepSpec, load_spec, parse_spec

__all__ = [
    "Case",
    "METRICS",
    "SpecError",
    "SweepSpec",
    "evaluate_case",
    "evaluate_cases",
    "load_spec",
    "parse_spec",
    "run_sweep",
]
