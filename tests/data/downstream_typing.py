"""A downstream user's file: the public API as the README and the docs use it.

tests/test_typing.py type-checks it with ``mypy --strict --disallow-any-expr``: every call is to a typed
function and no expression here has a type with ``Any`` in it, so nothing untyped reaches a user's strict
check from the package. The tests never run it (``main`` would solve gaits); only its types are checked.
NumPy arrays are left out: their shape type is ``tuple[Any, ...]`` in NumPy's own annotations.
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Literal, Optional, Tuple

from hipslip_casadi import (GaitNotFoundError, GaitResult, Parameters, PassiveSlip, SolverOptions, backend_for,
                            solve_gait)
from hipslip_casadi.gait import Given
from hipslip_casadi.calibration import (
    NORMALISATIONS,
    STIFFNESS_LAWS,
    CalibrationResult,
    Normalisation,
    StiffnessLaw,
    calibrate,
    metabolic_target,
)
from hipslip_casadi.continuation import (
    SPECIAL_TYPES,
    ContinuationPoint,
    ContinuationResult,
    SpecialPoint,
    SpecialType,
    continue_gait,
)
from hipslip_casadi.exceptions import CalibrationError, SimulationError
from hipslip_casadi.io import Cell, Row
from hipslip_casadi.loaders import (
    SavedFamily,
    SavedStudy,
    SavedSweep,
    load_family,
    load_gait,
    load_gaits,
    load_study,
    load_sweep,
    read_table,
)
from hipslip_casadi.parameters import DAMPING_MODELS, DampingLaw
from hipslip_casadi.sensitivities import Sensitivities, gait_sensitivities
from hipslip_casadi.simulation import REGULATORS, Regulator, Simulation, StrideRecord, simulate
from hipslip_casadi.sweep import Axis, SweepResult, SweepSpec, run_sweep


def parameters() -> Tuple[Parameters, Parameters, float]:
    """The README's first call, a copy with a field changed, and the derived values."""
    params = Parameters.from_relative_stiffness(10.0, landing_angle=1.13)
    stiff: Parameters = Parameters(stiffness=15000.0).replace(damping=0.0)
    record: Dict[str, object] = params.to_dict()
    vector: List[float] = params.vector()
    print(record, vector)
    return params, stiff, params.relative_stiffness + params.landing_angle_deg + params.touchdown_height


def options() -> Tuple[Regulator, Normalisation, StiffnessLaw, DampingLaw, SpecialType]:
    """The options are Literal types: a typo is a type error, and the tuples of names are typed by them."""
    regulator: Regulator = REGULATORS[0]
    normalisation: Normalisation = next(iter(NORMALISATIONS))
    law: StiffnessLaw = STIFFNESS_LAWS[0]
    held: Literal["none"] = "none"
    return (held if regulator == held else regulator), normalisation, law, DAMPING_MODELS[0], SPECIAL_TYPES[0]


def main(folder: Path) -> None:
    params, stiff, derived = parameters()
    gait: GaitResult = solve_gait(params, 3.0, options=SolverOptions())
    other = solve_gait(stiff, speed=3.5, initial_guess=gait)
    stable: bool = gait.stable and other.regulated_stable
    liftoff: float = gait.verification.liftoff_time
    print(derived, stable, liftoff, gait.status, gait.speed, gait.torque, backend_for("cvodes").name)
    td_vx, td_vy = gait.touchdown_velocity
    multiplier: Tuple[float, float] = gait.floquet_multipliers[0]
    residual: float = gait.residual_vector[0] + gait.verification.model_residual_vector[0]
    iterations: Optional[int] = gait.iterations
    record: Dict[str, object] = gait.to_dict()
    again: GaitResult = GaitResult.from_dict(record)
    print(td_vx + td_vy, multiplier, residual, iterations, again.guess(), gait.liftoff_state[1],
          gait.max_multiplier + gait.regulated_max_multiplier)
    passive = solve_gait(Parameters(damping=0.0), energy=900.0, model=PassiveSlip())
    slope: Optional[float] = passive.apex_map_slope
    target: float = passive.target
    given: Given = passive.equations.given
    print(slope, target, given, passive.system_energy)
    try:
        solve_gait(params, 25.0)
    except GaitNotFoundError as err:  # what was tried and the best residual, typed
        best: float = err.best_residual
        print(err.summary, err.tried, best, err.remedy, err.last_error)
    sens: Sensitivities = gait_sensitivities(gait)
    print(sens.elasticity("positive_work", "stiffness"), sens.value("stance_time"), sens.rows()[0], sens.to_dict())

    family: ContinuationResult = continue_gait(gait, "speed", 4.0)
    first: ContinuationPoint = family.points[0]
    specials: List[SpecialPoint] = list(family.special_points) + family.folds + family.special("fold")
    gaits: List[GaitResult] = family.gaits
    rows: List[Row] = family.rows(value_factor=1.0)
    tangent: float = first.tangent[0]
    print(first.torque, tangent, [s.type for s in specials], [s.interval[0] for s in specials], family.reached_target,
          len(gaits), rows)

    try:
        sim: Simulation = simulate(params, 5, (gait.speed, 0.0), gait.torque, regulator="solve")
    except SimulationError as fell:
        stride_index: int = fell.stride
        print(stride_index, fell.reason)
        raise
    stride: StrideRecord = sim.strides[-1]
    vx, vy = sim.final_touchdown_velocity
    cell: Cell = sim.rows()[0]["torque"]
    print(stride.average_speed, stride.liftoff_state[0], vx + vy, cell, sim.regulator, sim.to_dict())

    spec = SweepSpec(axes=(Axis("relative_stiffness", (10.0, 15.0)),), fixed={"speed": 3.0})
    done: SweepResult = run_sweep(spec, folder / "sweep", workers=1, reference={"relative_stiffness": 10.0},
                                  progress=lambda done, total, failed, elapsed: print(done / total, failed, elapsed))
    print(done.failed, done.rows[0], done.written[0].name, done.reference[0], spec.model.name)
    shape: Tuple[int, ...] = spec.shape
    print(shape, spec.size, spec.names, spec.axis("krel").label, spec.reference_index(), spec.spec_hash(),
          spec.to_dict(), spec.point_inputs((0,))[0].stiffness)

    try:
        fit: CalibrationResult = calibrate(metabolic_target(), normalisation="per-stride")
    except CalibrationError as rejected:
        chi2: float = rejected.best_chi_square
        print(chi2, rejected.best_values, rejected.tried)
        raise
    print(fit.to_dict())
    krel: float = fit.values["relative_stiffness"]
    print(krel, fit.chi_square, fit.normalisation, fit.stiffness_law, fit.gaits)

    saved: GaitResult = load_gait(folder / "gait.json")
    named: Dict[str, GaitResult] = load_gaits(folder / "gaits.json")
    table: List[Row] = read_table(folder / "sweep" / "sweep.csv", "sweep_row")
    sweep: SavedSweep = load_sweep(folder / "sweep")
    family_back: SavedFamily = load_family(folder / "family")
    study: SavedStudy = load_study(folder / "study")
    points: List[Row] = family_back.points
    tables: Dict[str, List[Row]] = study.tables
    total: Optional[object] = sweep.summary.get("points")
    print(saved.speed, named, table, sweep.spec.axes[0].name, sweep.rows[0], points, tables, total)
