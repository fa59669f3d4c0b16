"""Code generation of the compiled backend: the C source of the stated functions (:mod:`.statement`)."""

from __future__ import annotations

from typing import Tuple

import casadi as ca

from ...gait import GaitEquations
from .check import step_doubling_function
from .dense import summary_function
from .statement import function_suffix, symbolic_functions

__all__ = ["generate_source"]


def generate_source(equations: GaitEquations, steps: int) -> Tuple[str, str, str, str]:
    """``(C source, newton, details and residual function names)``, deterministic for given inputs and CasADi.

    The source also holds the dense check of the stance nodes, :func:`.dense.summary_function` (named
    :func:`.dense.summary_name` of ``steps``), and for an even ``steps`` the step-doubling check of a
    ``steps / 2``-step evaluation against this one, :func:`.check.step_doubling_function`.

    Parameters
    ----------
    equations : GaitEquations
        The gait equations (and model) stated (:func:`.statement.symbolic_functions`).
    steps : int
        Runge-Kutta steps over the stance (:attr:`FastOptions.steps`, in [4, 1000] there).
    """
    newton, details, residual, check = symbolic_functions(equations, steps)
    cg = ca.CodeGenerator(f"hipslip_fast_{function_suffix(equations, steps)}.c",
                          {"with_header": False, "verbose": False})
    cg.add(newton)
    cg.add(details)
    cg.add(residual)
    cg.add(summary_function(steps))
    if steps % 2 == 0:
        cg.add(step_doubling_function(check, steps))
    return cg.dump(), newton.name(), details.name(), residual.name()
