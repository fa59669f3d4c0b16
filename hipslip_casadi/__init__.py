"""hipslip-casadi: periodic gaits and energetics of the Hip-Actuated SLIP running model.

Reproduces Ackerman & Seipel (2016), J. Biomech., with CasADi and CVODES.

>>> from hipslip_casadi import Parameters, solve_gait
>>> gait = solve_gait(Parameters(), speed=3.0)

Layers, bottom up: :mod:`.parameters` and :mod:`.validation`; the model
(:mod:`.model`, equations in :mod:`.dynamics`); the gait equations, results and
verification (:mod:`.gait`); the backends (:mod:`.backends`); the analyses
(:mod:`.stability`, :mod:`.sensitivities`, :mod:`.simulation`,
:mod:`.continuation`, :mod:`.optimal_control`, :mod:`.sweep`); presentation and
the command line on top. A backend is chosen in one place,
:func:`backend_for` (a name, options, a factory or an object implementing
:class:`GaitBackend`); ``solve_gait``, ``verify_gait`` and every analysis take
``backend=``.
"""

__version__ = "0.1.0"

from . import exceptions  # noqa: E402
from .backends import backend_for, solve_gait, verify_gait  # noqa: E402
from .backends.compiled import FastOptions, solve_gait_fast, verify_gait_fast  # noqa: E402
from .backends.cvodes import SolverOptions, get_stride_map  # noqa: E402
from .exceptions import *  # noqa: E402,F401,F403 - every error of the package, named in exceptions.__all__
from .gait import (  # noqa: E402
    GaitBackend,
    GaitEquations,
    GaitGuess,
    GaitResult,
    IntegratorSettings,
    LiftoffRule,
    SpeedMeasure,
    gaits_to_pandas,
)
from .model import GaitModel, HipSlip, PassiveSlip, SwingLegRetraction  # noqa: E402
from .provenance import show_versions  # noqa: E402
from .parameters import NOMINAL_GRAVITY, NOMINAL_MASS, Parameters  # noqa: E402
from . import verdicts  # noqa: E402
from .verdicts import Verdict, follow_verdict, round_half_even  # noqa: E402

__all__ = [
    "Parameters",
    "NOMINAL_MASS",
    "NOMINAL_GRAVITY",
    "GaitModel",
    "HipSlip",
    "SwingLegRetraction",
    "PassiveSlip",
    "GaitEquations",
    "SpeedMeasure",
    "LiftoffRule",
    "solve_gait",
    "verify_gait",
    "backend_for",
    "GaitBackend",
    "solve_gait_fast",
    "verify_gait_fast",
    "FastOptions",
    "GaitResult",
    "GaitGuess",
    "gaits_to_pandas",
    "show_versions",
    "SolverOptions",
    "IntegratorSettings",
    "get_stride_map",
    "verdicts",
    "Verdict",
    "follow_verdict",
    "round_half_even",
    "__version__",
    *exceptions.__all__,
]
