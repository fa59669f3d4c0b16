"""The command line words a failure from the error's type and fields, never from its message's text.

Each remedy kind is provoked at its raise site (cheaply: toy residuals, a stand-in solver, a rejected
compiled check) and carried through ``hipslip solve`` to its one line on stderr.
"""

import ast
import types
from pathlib import Path
from typing import get_args

import numpy as np
import pytest

from hipslip_casadi import Parameters
from hipslip_casadi.cli import REMEDY_WORDS, cli_message, exit_status, main
from hipslip_casadi.exceptions import (
    PYTHON_REMEDIES,
    GaitNotFoundError,
    NonConvergenceError,
    Remedy,
    RemedyKind,
    ResidualToleranceError,
    SimulationError,
)

CLOSER = "start closer to the target (change one parameter at a time, or follow the family with hipslip continue)"


def _fold():
    inner = NonConvergenceError("the kinsol rootfinder did not converge (status X)", tried="kinsol",
                                best_residual=3e-4, remedy=Remedy("raise_max_iter", "SolverOptions.max_iter", 50))
    return NonConvergenceError("the gait family could not be followed past speed=1.5", last_error=inner,
                               remedy=Remedy("closer_start"), tried="12 steps", best_residual=1e-5)


def test_the_python_message_names_python_words_and_every_detail():
    err = _fold()
    assert str(err) == ("the gait family could not be followed past speed=1.5; last error: the kinsol rootfinder did "
                        "not converge (status X); raise SolverOptions.max_iter or give a closer initial_guess; tried: "
                        "kinsol; best residual 0.0003; start closer to the target with initial_guess; tried: 12 steps; "
                        "best residual 1e-05")
    assert err.summary == "the gait family could not be followed past speed=1.5" and err.remedy.kind == "closer_start"


def test_the_cli_line_comes_from_the_fields_not_the_message(monkeypatch):
    err = _fold()
    line = ("the gait family could not be followed past speed=1.5; last error: the kinsol rootfinder did not converge "
            f"(status X); tried: kinsol; {CLOSER}; tried: 12 steps; best residual 1e-05")
    assert cli_message(err) == line  # the inner's advice is the line's own: said once; one best residual
    assert exit_status(err) == (1, "hipslip: no gait found: " + line)
    # the same fields under another message, and other Python words: the same line
    err.args = ("a message worded quite differently",)
    monkeypatch.setitem(PYTHON_REMEDIES, "closer_start", "try initial_guess=another_gait")
    monkeypatch.setitem(PYTHON_REMEDIES, "raise_max_iter", "set {option} higher")
    reworded = _fold()
    assert "another_gait" in str(reworded) and "set SolverOptions.max_iter higher" in str(reworded)
    assert cli_message(err) == cli_message(reworded) == line
    # different fields, a different line: the advice of an inner failure that the line does not give is kept
    other = NonConvergenceError("no gait", last_error=reworded.last_error)
    assert cli_message(other) == ("no gait; last error: the kinsol rootfinder did not converge (status X); "
                                  f"{CLOSER}; tried: kinsol")


def test_every_remedy_kind_is_worded_for_both_readers():
    kinds = set(get_args(RemedyKind))
    assert kinds == set(REMEDY_WORDS) == set(PYTHON_REMEDIES)
    for words in REMEDY_WORDS.values():
        assert not any(name in words for name in ("initial_guess", "Options", "solve_gait", "max_iter")), words


def test_the_cli_reads_no_message_text():
    """cli.py imports no regular expressions and neither searches nor rewrites an error's text."""
    import hipslip_casadi.cli as cli

    tree = ast.parse(Path(cli.__file__).read_text())
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert not imported & {"re", "fnmatch", "difflib"}
    text_reading = {"sub", "subn", "search", "match", "fullmatch", "findall", "finditer", "replace", "partition",
                    "rpartition", "removeprefix", "removesuffix", "find", "rfind", "index", "count", "startswith",
                    "endswith", "split", "rsplit", "splitlines", "strip"}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in text_reading:
            # what it reads is the command line, its own table or a log record, never an error
            assert _root(node.func.value) in ("arg", "m", "msg"), ast.unparse(node)


def test_no_command_imports_regular_expressions():
    """No command module rewrites a message of the layers below with a regular expression (hipslip continue did:
    the continuation now names its parameter as the command gives it, and says why it stopped as data)."""
    import hipslip_casadi.commands as commands

    for path in sorted(Path(commands.__file__).parent.glob("*.py")):
        tree = ast.parse(path.read_text())
        imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
        imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
        assert "re" not in imported, path.name


def _root(expr):
    """The name an expression such as ``m.split(':')[0]`` starts from."""
    while not isinstance(expr, ast.Name):
        expr = expr.func if isinstance(expr, ast.Call) else expr.value
    return expr.id


def test_in_context_keeps_the_type_and_fields():
    err = SimulationError("the body fell", stride=3, tried="3 strides", best_residual=0.5,
                          remedy=Remedy("closer_start"))
    case = err.in_context("case 'a': ")
    assert type(case) is SimulationError and case.stride == 3 and case.reason == "the body fell"
    assert str(case) == "case 'a': " + str(err)
    assert cli_message(case) == f"case 'a': stride 3: the body fell; {CLOSER}; tried: 3 strides; best residual 0.5"


def test_an_error_made_without_its_fields_is_given_as_it_is():
    class OwnError(GaitNotFoundError):  # a backend's own error that does not call GaitNotFoundError.__init__
        def __init__(self, message):
            RuntimeError.__init__(self, message)

    assert exit_status(OwnError("no gait here")) == (1, "hipslip: no gait found: no gait here")


# ---------------------------------------------------------------- each remedy kind from its raise site


def _continuation_out_of_solves():
    from hipslip_casadi import SolverOptions, solve_gait

    solve_gait(Parameters(), speed=4.0, options=SolverOptions(max_continuation_steps=1))


def _broyden_out_of_iterations():
    from hipslip_casadi.backends.quasi_newton import broyden_newton

    def evaluate(w, jacobian):  # w^2 + 1 = 0 has no real root: Newton halves its way towards 0
        return {"residual": w**2 + 1.0, **({"jacobian": np.diag(2 * w)} if jacobian else {})}

    broyden_newton(evaluate, np.ones(4), tolerance=1e-12, residual_tolerance=1e-9, max_iter=3)


def _kinsol_out_of_iterations():
    from hipslip_casadi.backends.cvodes import CvodesBackend

    class Rootfinder:  # KINSOL's answer when it stops without success and without raising
        def __call__(self, w0, pv):
            return w0

        def stats(self):
            return {"success": False, "return_status": "KIN_MAXITER_REACHED", "iter_count": 10}

    fake = types.SimpleNamespace(rootfinder=Rootfinder(), options=types.SimpleNamespace(max_iter=10))
    fake._more_iterations = lambda: CvodesBackend._more_iterations(fake)
    CvodesBackend._solve_kinsol(fake, np.array([200.0, 3.0, -0.6, 0.2]), np.zeros(1), 3.0, check=False)


def _compiled_newton_out_of_iterations():
    from hipslip_casadi.backends.compiled.newton import newton
    from hipslip_casadi.backends.compiled.options import FastOptions

    def newton_step(w, p, speed):
        r = w**2 + 1.0
        return r, -r / (2 * w)

    funcs = types.SimpleNamespace(newton_step=newton_step, residual=lambda w, p, speed: w**2 + 1.0)
    newton(funcs, np.ones(4), None, 3.0, FastOptions(max_iter=1))


def _ipopt_not_solved():
    from hipslip_casadi.backends.ipopt import ipopt_solve

    class Solver:  # IPOPT's answer at its iteration limit
        def __call__(self, **kwargs):
            return {"x": kwargs["x0"]}

        def stats(self):
            return {"return_status": "Maximum_Iterations_Exceeded", "iter_count": 3}

    ipopt_solve(Solver(), np.array([200.0, 3.0, -0.6, 0.2]), np.zeros(1), 3.0)


def _compiled_stance_too_coarse(monkeypatch):
    from hipslip_casadi.backends.compiled import backend

    def rejected(*args, **kwargs):
        raise ResidualToleranceError("the re-simulated stride is 2e-08 m/s from periodic", tried="CVODES",
                                     best_residual=2e-8)

    monkeypatch.setattr(backend, "check_model_rules", rejected)
    fake = types.SimpleNamespace(_step_doubling_check=lambda *a: None, _three_level_check=lambda *a: None,
                                 equations=None,
                                 options=types.SimpleNamespace(steps=40, verify_points=1, model_tolerance=1e-9,
                                                               liftoff_tolerance=1e-9))
    backend.CompiledBackend.model_check_from(fake, Parameters(), 3.0, np.zeros(4), {}, None)  # doubling inconclusive


@pytest.mark.parametrize("provoke, kind, python, line", [
    (_continuation_out_of_solves, "closer_start", "start closer to the target with initial_guess",
     "the continuation to the target needed more than max_continuation_steps = 1 solves (34.8% of the way); "
     f"{CLOSER}; tried: 1 continuation steps with newton"),
    (_broyden_out_of_iterations, "raise_max_iter", "raise SolverOptions.max_iter or give a closer initial_guess",
     f"Newton's method did not converge in 3 iterations; {CLOSER}; best residual 1"),
    (_kinsol_out_of_iterations, "raise_max_iter", "raise SolverOptions.max_iter or give a closer initial_guess",
     f"the kinsol rootfinder did not converge (status KIN_MAXITER_REACHED); {CLOSER}"),
    (_compiled_newton_out_of_iterations, "raise_max_iter", "raise FastOptions.max_iter or give a closer initial_guess",
     f"Newton did not converge in 1 iterations; {CLOSER}; best residual 1.25"),
    (_ipopt_not_solved, "other_method", "give a closer initial_guess or another method",
     "IPOPT did not solve the gait equations (status Maximum_Iterations_Exceeded after 3 iterations); start closer "
     "to the target or choose another --method"),
    (_compiled_stance_too_coarse, "finer_steps", "use the CVODES backend (solve_gait) or more FastOptions.steps",
     "the re-simulated stride is 2e-08 m/s from periodic; the 40-step compiled stance is too coarse for these "
     "parameters; use --backend cvodes or more --steps; tried: CVODES; best residual 2e-08"),
], ids=["continuation", "cvodes-newton", "cvodes-kinsol", "compiled-newton", "ipopt", "compiled-steps"])
def test_each_remedy_from_its_raise_site_through_the_command_line(capfd, monkeypatch, provoke, kind, python, line):
    with pytest.raises(GaitNotFoundError) as info:
        provoke(monkeypatch) if provoke is _compiled_stance_too_coarse else provoke()
    err = info.value
    assert err.remedy is not None and err.remedy.kind == kind and python in str(err)
    from hipslip_casadi.commands import solve

    def failing(*args, **kwargs):
        raise err

    monkeypatch.setattr(solve, "solve_gait", failing)
    assert main(["solve"]) == 1
    out, stderr = capfd.readouterr()
    assert out == "" and stderr == f"hipslip: no gait found: {line}\n"


def test_the_iteration_limit_is_a_field():
    with pytest.raises(NonConvergenceError) as info:
        _broyden_out_of_iterations()
    assert info.value.remedy == Remedy("raise_max_iter", "SolverOptions.max_iter", 3)


def test_a_study_case_failure_keeps_type_and_fields(monkeypatch):
    """study.solve_cases names the failed case without folding the message into new text: the CLI line is
    worded from the fields (no Python words, tried and the best residual once)."""
    import hipslip_casadi.study as study

    def fail(*args, **kwargs):
        raise NonConvergenceError("the kinsol rootfinder did not converge", tried="kinsol", best_residual=2e-3,
                                  remedy=Remedy("closer_start"))

    monkeypatch.setattr(study, "solve_gait", fail)
    with pytest.raises(NonConvergenceError) as info:
        study.solve_cases([study.Case("a", Parameters())])
    err = info.value
    assert err.summary == "case 'a': the kinsol rootfinder did not converge" and err.remedy.kind == "closer_start"
    line = cli_message(err)
    assert line == f"case 'a': the kinsol rootfinder did not converge; {CLOSER}; tried: kinsol; best residual 0.002"
    assert "initial_guess" not in line and line.count("tried:") == 1
    recorded = study.solve_cases([study.Case("a", Parameters())], failures="record")["a"]
    assert type(recorded) is NonConvergenceError and cli_message(recorded) == line
