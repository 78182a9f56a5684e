"""Solver outcomes as an enum: what a region point's NLP solve ended in, with a message that says
what it means and what to try (IPOPT's and CasADi SQP's return strings are mapped once, here)."""

from __future__ import annotations

import enum

__all__ = ["SolverStatus"]


class SolverStatus(enum.Enum):
    """The outcome of one NLP solve; :attr:`ok` for a converged solution."""

    SOLVED = "solved"
    ACCEPTABLE = "acceptable"
    INFEASIBLE = "infeasible"
    MAX_ITERATIONS = "max_iterations"
    RESTORATION_FAILED = "restoration_failed"
    SMALL_STEP = "small_step"
    DIVERGING = "diverging"
    INVALID_NUMBER = "invalid_number"
    INTERRUPTED = "interrupted"
    NOT_RUN = "not_run"
    FAILED = "failed"

    @property
    def ok(self) -> bool:
        """Converged to the requested (or the acceptable) tolerance."""
        return self in (SolverStatus.SOLVED, SolverStatus.ACCEPTABLE)

    @property
    def message(self) -> str:
        return _MESSAGES[self]

    @classmethod
    def from_solver(cls, status: str) -> SolverStatus:
        """Map an IPOPT or sqpmethod return status string."""
        return _IPOPT.get(status, cls.FAILED)

    def __str__(self) -> str:
        return self.value


_IPOPT = {
    "Solve_Succeeded": SolverStatus.SOLVED,
    "Solved_To_Acceptable_Level": SolverStatus.ACCEPTABLE,
    "Infeasible_Problem_Detected": SolverStatus.INFEASIBLE,
    "Maximum_Iterations_Exceeded": SolverStatus.MAX_ITERATIONS,
    "Restoration_Failed": SolverStatus.RESTORATION_FAILED,
    "Search_Direction_Becomes_Too_Small": SolverStatus.SMALL_STEP,
    "Diverging_Iterates": SolverStatus.DIVERGING,
    "Invalid_Number_Detected": SolverStatus.INVALID_NUMBER,
    "User_Requested_Stop": SolverStatus.INTERRUPTED,
    "not_run": SolverStatus.NOT_RUN,
}

_MESSAGES = {
    SolverStatus.SOLVED: "converged",
    SolverStatus.ACCEPTABLE: "converged to the acceptable tolerance",
    SolverStatus.INFEASIBLE: "the solver detected local infeasibility (a local 'no': usually outside the region)",
    SolverStatus.MAX_ITERATIONS: "iteration limit reached: try a better starting point or raise max_iter",
    SolverStatus.RESTORATION_FAILED: "feasibility restoration failed: the start is far from the feasible set",
    SolverStatus.SMALL_STEP: "search direction too small: a degenerate point, often on a region's corner",
    SolverStatus.DIVERGING: "iterates diverged: an unbounded direction (check the control box)",
    SolverStatus.INVALID_NUMBER: "NaN or inf in the model's equations at a trial point",
    SolverStatus.INTERRUPTED: "interrupted (Ctrl-C)",
    SolverStatus.NOT_RUN: "not solved",
    SolverStatus.FAILED: "the solver failed for another reason",
}
