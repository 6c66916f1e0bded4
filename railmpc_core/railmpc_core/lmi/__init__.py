"""The LMI-MPC of Theorem 3.1 (Orukpe et al. 2008): weights, H-infinity oracle, scaled LMI, solvers.

Entry point: ``LmiMpcSolver(model, LmiConfig(...)).solve(x0) -> LmiResult``. Derivation: docs/lmi.md.
"""

from railmpc_core.lmi.backends import ALL_BACKENDS, BACKENDS, REFERENCE_BACKENDS
from railmpc_core.lmi.oracle import HinfSolution, InfeasibleGammaError, hinf_oracle, min_feasible_gamma2
from railmpc_core.lmi.solver import (
    DEFAULT_BACKEND,
    DEFAULT_WBAR,
    PATHS,
    SUGGESTED_DEFL_MAX,
    SUGGESTED_U_MAX,
    LmiConfig,
    LmiMpcSolver,
    LmiResult,
    check_constraints,
)
from railmpc_core.lmi.weights import PerformanceOutput, Weights, performance_output

__all__ = [
    "ALL_BACKENDS", "BACKENDS", "REFERENCE_BACKENDS", "DEFAULT_BACKEND", "DEFAULT_WBAR", "PATHS",
    "SUGGESTED_DEFL_MAX", "SUGGESTED_U_MAX",
    "HinfSolution", "InfeasibleGammaError", "LmiConfig", "LmiMpcSolver", "LmiResult", "PerformanceOutput",
    "Weights", "check_constraints", "hinf_oracle", "min_feasible_gamma2", "performance_output",
]
