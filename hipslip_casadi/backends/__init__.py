"""Backends: how the gait equations are solved, behind the gait layer's :class:`~hipslip_casadi.gait.GaitBackend`.

* :mod:`.cvodes` -- the reference: CVODES (adaptive, 1e-10) and Newton's method (or KINSOL, or IPOPT);
* :mod:`.compiled` -- the fast path: a fixed-step Runge-Kutta stance in generated C and Newton's method.
* :mod:`.batched` -- the compiled equations on many points at once: lines of gaits in lock step (a sweep's).

A backend is built for one :class:`~hipslip_casadi.gait.GaitEquations`, damping
model and option set. What it provides is small (the protocol,
:mod:`hipslip_casadi.gait.backend`) and everything else is shared: the
continuation to a target (:func:`hipslip_casadi.gait.find_unknowns`), the
verification (:func:`hipslip_casadi.gait.verify`), the Floquet multipliers
(:func:`hipslip_casadi.gait.return_map_jacobians`).

The one door: :func:`backend_for` turns a backend name (``"cvodes"``,
``"compiled"`` or one registered by another package under the entry-point group
:data:`ENTRY_POINT_GROUP`), an options object (:class:`~hipslip_casadi.SolverOptions`
or :class:`~hipslip_casadi.FastOptions`), a factory or a backend object into a
backend; :func:`solve_gait` and :func:`verify_gait` and every analysis take
their backend from it, so a new backend touches nothing above it.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable, Dict, Optional, Tuple, TypeGuard, Union, cast

from ..exceptions import ParameterError
from ..gait import GaitEquations, GaitOptions, GaitResult
from ..gait.equations import equations_for
from ..gait.verification import LaneBackend
from ..gait.backend import (
    EVALUATION_CACHE_SIZE,
    EvaluationMemo,
    GaitBackend,
    solve,
    solve_inputs,
    solve_steps,
    verify_candidate,
)
from ..gait.homotopy import Steps
from ..model import GaitModel
from ..parameters import Parameters
from ..validation import check_choice

__all__ = ["GaitBackend", "LaneBackend", "solve", "solve_inputs", "verify_candidate", "BACKENDS",
           "EVALUATION_CACHE_SIZE", "EvaluationMemo", "ENTRY_POINT_GROUP", "BackendSpec", "backend_for",
           "backend_names", "check_backend_name", "line_solver", "solve_gait", "solve_gait_steps", "verify_gait"]

#: The entry-point group under which another package registers a backend factory by name: the factory is called
#: as ``factory(options, model=..., equations=...)`` and returns a :class:`GaitBackend`.
ENTRY_POINT_GROUP = "hipslip_casadi.backends"
#: The built-in factories (module, name): found without installation metadata.
_BUILT_IN = {"cvodes": ("hipslip_casadi.backends.cvodes", "cvodes_backend"),
             "compiled": ("hipslip_casadi.backends.compiled", "compiled_backend"),
             "batched": ("hipslip_casadi.backends.batched", "batched_backend")}
#: The built-in backends' names, as the command line takes them: the batched backend too (a sweep hands it
#: each chain's runs of points as lines, :func:`hipslip_casadi.sweep.executors.solve_task`).
BACKENDS = tuple(_BUILT_IN)

#: What :func:`backend_for` takes.
BackendSpec = Union[None, str, GaitOptions, GaitBackend, Callable[..., GaitBackend]]


def _entry_points() -> Dict[str, Any]:
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def backend_names() -> Tuple[str, ...]:
    """The backends a name can select: the built-in ones, then those registered under :data:`ENTRY_POINT_GROUP`."""
    return BACKENDS + tuple(sorted(n for n in _entry_points() if n not in BACKENDS))


def check_backend_name(name: str, value: Any) -> str:
    """``value`` if it is one of :func:`backend_names`, else ParameterError naming the input ``name`` and the
    choices. A built-in name is taken without asking the installed packages for their entry points (a scan of
    every distribution's metadata, tens of milliseconds each time).

    Parameters
    ----------
    name : str
        The input's name, used in the message (``"backend"``, ``"--backend"``).
    value : object
        The backend's name.
    """
    if isinstance(value, str) and value in BACKENDS:
        return value
    return check_choice(name, value, backend_names())


def _factory(name: str) -> Callable[..., GaitBackend]:
    if name in _BUILT_IN:
        module, attr = _BUILT_IN[name]
        try:
            return getattr(importlib.import_module(module), attr)
        except ImportError as err:
            raise ParameterError(f"backend {name!r} is not available ({err}); use backend 'cvodes'") from None
    found = _entry_points().get(name)
    if found is None:
        raise ParameterError(f"backend must be one of {', '.join(backend_names())} (or a backend object), "
                             f"got {name!r}")
    return found.load()


def _options_backend(options: GaitOptions) -> str:
    """The backend an options object configures (its class's ``backend_name``)."""
    if options.backend_name is None:
        raise ParameterError(f"options of type {type(options).__name__} select no backend; give backend= as well")
    return options.backend_name


#: Whether objects of a type implement :class:`GaitBackend`, by type: the runtime protocol check looks up every
#: member (tens of microseconds, on every solve of a sweep); a backend's members are those of its class.
_BACKEND_TYPES: Dict[type, bool] = {}


def _is_backend(obj: Any) -> TypeGuard[GaitBackend]:
    """``isinstance(obj, GaitBackend)``, remembered per type (a type's instances have the same members)."""
    kind = type(obj)
    known = _BACKEND_TYPES.get(kind)
    if known is None:
        known = _BACKEND_TYPES[kind] = isinstance(obj, GaitBackend)
    return known


def backend_for(spec: BackendSpec = None, *, options: Optional[GaitOptions] = None,
                model: Optional[GaitModel] = None, equations: Optional[GaitEquations] = None) -> GaitBackend:
    """The backend of a name, options object, factory or backend object (the one place a backend is chosen).

    Parameters
    ----------
    spec : None, str, GaitOptions, GaitBackend or callable
        * None: the backend of ``options`` (the CVODES reference if ``options`` is None or not a backend's);
        * a name: ``"cvodes"``, ``"compiled"``, ``"batched"`` or one registered under :data:`ENTRY_POINT_GROUP`;
        * an options object: :class:`~hipslip_casadi.SolverOptions` selects CVODES,
          :class:`~hipslip_casadi.FastOptions` the compiled backend (with those options);
        * an object implementing :class:`GaitBackend`: itself (built for ``model``/``equations`` when given);
        * any other callable: a factory, called as ``spec(options, model=, equations=)``.
    options : GaitOptions, optional
        The backend's options (default its own); with a name or a factory.
    model : GaitModel, optional
        The model (default the paper's).
    equations : GaitEquations, optional
        Gait equations with a non-default speed measure or liftoff rule; at most one of ``model`` and this.

    Raises
    ------
    ParameterError
        An unknown name, options that select no backend, or a backend object of another model (its damping law included).
    """
    if spec is None:  # options that are not a backend's are refused by the reference's own check
        spec = options if isinstance(options, GaitOptions) else "cvodes"
    if isinstance(spec, GaitOptions):
        options, spec = spec, _options_backend(spec)
    if isinstance(spec, str):
        name, spec = spec, _factory(spec)
        if name == "batched" and not isinstance(equations_for(model, equations), GaitEquations):
            phased = equations_for(model, equations).model
            raise ParameterError(f"backend {name!r} solves stance-flight gaits; {phased.name} states its own phases "
                                 f"({', '.join(ph.name for ph in getattr(phased, 'phases', ()))}): use backend "
                                 "'cvodes' or 'compiled'")
    elif _is_backend(spec):
        if (model is not None or equations is not None) and spec.equations != equations_for(model, equations):
            raise ParameterError(f"backend is built for {spec.equations.describe()}, not "
                                 f"{equations_for(model, equations).describe()}")
        return spec
    elif not callable(spec):
        raise ParameterError(f"backend must be a name ({', '.join(backend_names())}), options, a GaitBackend or a "
                             f"factory, got {type(spec).__name__}")
    backend = spec(options, model=model, equations=equations)
    if not _is_backend(backend):
        raise ParameterError(f"backend factory {spec!r} returned {type(backend).__name__}, not a GaitBackend")
    return backend


def line_solver(spec: BackendSpec, *, equations: Optional[GaitEquations] = None, several: bool = False
                ) -> Optional[Callable[..., Any]]:
    """The line solve of a backend that solves lines of gaits in lock step, else None (a sweep then solves its
    points one by one).

    The batched backend's :meth:`~hipslip_casadi.backends.batched.backend.BatchedBackend.solve_line`
    (``(params_list, speeds, start_guess) -> LineSolution``); a sweep hands it its chains' runs of points
    (:func:`hipslip_casadi.sweep.executors.solve_task`). With ``several``, its
    :meth:`~hipslip_casadi.backends.batched.backend.BatchedBackend.solve_lines` (``(lines, before=, speeds=)``: a
    LineSolution a line, each line's gaits those it has alone), for a sweep's task of several lines
    (:func:`hipslip_casadi.sweep.executors.solve_tasks`).

    Parameters
    ----------
    spec : str, GaitOptions, GaitBackend or callable
        As for :func:`backend_for`.
    equations : GaitEquations, optional
        As for :func:`backend_for`.
    several : bool
        The solve of several lines together; default False: of one line.
    """
    backend = backend_for(spec, equations=equations)
    if backend.name != "batched":
        return None
    return cast(Any, backend).solve_lines if several else cast(Any, backend).solve_line


def solve_gait(params: Optional[Parameters] = None, speed: Optional[float] = None, *, energy: Optional[float] = None,
               initial_guess: Any = None, options: Optional[GaitOptions] = None, model: Optional[GaitModel] = None,
               equations: Optional[GaitEquations] = None, backend: BackendSpec = None) -> GaitResult:
    """Find and verify the periodic gait of a model at a target speed (or system energy), on any backend.

    Parameters
    ----------
    params : Parameters, optional
        Model parameters; default :class:`Parameters()` (Table 1, k = 10 kN/m).
    speed : float, optional
        Target speed (m/s), in (0, 100); default 3 (without ``energy``). With equations whose
        :attr:`~hipslip_casadi.gait.GaitEquations.given` is ``"energy"``, the target energy (J) instead.
    energy : float, optional
        The system energy at touchdown (J, :meth:`~hipslip_casadi.model.GaitModel.system_energy`) instead of
        the speed: the gait equations with the energy given (:meth:`~hipslip_casadi.gait.GaitEquations.with_given`),
        the parameterisation of the passive SLIP's families (zero damping: the torque solves to zero). Not
        with ``speed``. The start is then the model's :meth:`~hipslip_casadi.model.GaitModel.reference_start`
        of that parameterisation.
    initial_guess : GaitResult, GaitGuess or None
        * None: continue from the model's reference gait (the paper's nominal
          parameters at 3 m/s) to ``params`` and ``speed``;
        * a :class:`GaitResult` (a neighbouring gait of the same model): continue
          from its parameters and speed, so the solution stays on its branch;
        * a :class:`GaitGuess`: one direct rootfinder solve from it.
    options : SolverOptions or FastOptions, optional
        The backend's options; without ``backend`` their type selects it. Default the backend's own.
    model : GaitModel, optional
        The model (default the paper's, :class:`hipslip_casadi.model.HipSlip`).
    equations : GaitEquations, optional
        The gait equations with a non-default speed measure or liftoff rule (it names its model).
    backend : str, GaitBackend or callable, optional
        As for :func:`backend_for`: ``"cvodes"`` (the reference, the default), ``"compiled"``, a registered
        name, a backend object or a factory.

    Returns
    -------
    GaitResult
        A verified gait.

    Raises
    ------
    ParameterError
        Invalid input.
    GaitNotFoundError
        No verified gait (subclasses say why: NonConvergenceError,
        ResidualNaNError, ResidualToleranceError, InvalidGaitError).
    CompilationError
        The compiled backend's C code could not be compiled or loaded.
    """
    if energy is not None:
        if speed is not None:
            raise ParameterError("give the gait's speed or its energy, not both")
        equations, model, speed = equations_for(model, equations).with_given("energy"), None, energy
    elif speed is not None and equations is None and equations_for(model, None).given == "energy":
        raise ParameterError(f"{equations_for(model, None).model.name}'s gaits are solved with the system energy "
                             "given: give energy=... (J), not a speed")
    chosen = backend_for(backend, options=options, model=model, equations=equations)
    params, target = solve_inputs(params, 3.0 if speed is None else speed, chosen.equations)
    return solve(chosen, params, target, initial_guess)


def solve_gait_steps(params: Optional[Parameters], speed: float, *, initial_guess: Any = None,
                     options: Optional[GaitOptions] = None, equations: Optional[GaitEquations] = None,
                     backend: BackendSpec = None) -> Steps:
    """The steps of :func:`solve_gait` for a target of the equations (its inputs checked now, as it checks them):
    run them alone (:func:`hipslip_casadi.gait.homotopy.drive`: then it is :func:`solve_gait`) or with many
    others in lock step (:func:`hipslip_casadi.gait.lockstep.drive_lanes`: each gait as found alone).

    Parameters
    ----------
    params, speed, initial_guess, options, equations, backend
        As in :func:`solve_gait` (``speed`` the target of ``equations``: a speed, m/s, or their energy, J).
    """
    chosen = backend_for(backend, options=options, equations=equations)
    params, target = solve_inputs(params, speed, chosen.equations)
    return solve_steps(chosen, params, target, initial_guess)


def verify_gait(params: Parameters, speed: float, unknowns: Any, *, options: Optional[GaitOptions] = None,
                model: Optional[GaitModel] = None, equations: Optional[GaitEquations] = None,
                status: str = "unverified", iterations: Optional[int] = None, steps: int = 0,
                t_start: Optional[float] = None, backend: BackendSpec = None) -> GaitResult:
    """Verify a candidate gait (tau, vx, vy, T_s) with a backend and build its :class:`GaitResult`.

    Parameters
    ----------
    params, speed, unknowns
        The gait's parameters, the target speed (m/s, in (0, 100)) and the candidate (tau N m, vx m/s,
        vy m/s, T_s s), as for :func:`verify_candidate`.
    options : SolverOptions or FastOptions, optional
        As in :func:`solve_gait` (its tolerances are the acceptance thresholds).
    model, equations, backend
        As in :func:`solve_gait`.
    status, iterations, steps, t_start
        What the solve that found the candidate reports, recorded in the result (as in
        :func:`hipslip_casadi.gait.verify`); default ``"unverified"``, None, 0, now.

    Raises
    ------
    ParameterError, ResidualNaNError, ResidualToleranceError, InvalidGaitError, CompilationError
    """
    chosen = backend_for(backend, options=options, model=model, equations=equations)
    return verify_candidate(chosen, params, speed, unknowns, status=status, iterations=iterations, steps=steps,
                            t_start=t_start)
