"""What the study computes (:class:`Config`: the full study by default, :data:`COARSE` for tests) and what it
computed (:class:`Results`, from which the files and the report are drawn).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Tuple

from hipslip_casadi.calibration import NORMALISATIONS

#: The fits of item 4: (label, free parameters), each from two starts.
FITS = (
    ("Krel", ("relative_stiffness",)),
    ("Krel, c", ("relative_stiffness", "damping")),
    ("Krel, c, beta", ("relative_stiffness", "damping", "landing_angle")),
    ("k", ("stiffness",)),
)
#: Body weights (%) below 100/25 solved for the low-body-weight curve, each continued from the one above.
LOW_BODY_WEIGHTS = (20.0, 15.0, 10.0, 7.5, 5.0, 4.0, 3.0, 2.0, 1.0)


@dataclass(frozen=True)
class Config:
    """What the study computes (the defaults are the full study; tests use :data:`COARSE`)."""

    normalisations: Tuple[str, ...] = tuple(NORMALISATIONS)
    optimal: bool = True
    fits: Tuple[Tuple[str, Tuple[str, ...]], ...] = FITS
    starts: int = 2
    profile_points: int = 15
    band_samples: int = 500
    low_body_weights: Tuple[float, ...] = LOW_BODY_WEIGHTS
    mechanics_fits: bool = True
    synthetic_check: bool = True


#: A quick configuration for tests: two normalisations, Krel alone from one start, no optimal torque.
COARSE = Config(normalisations=("per-stride", "per-second"), optimal=False, fits=FITS[:1], starts=1,
                profile_points=3, band_samples=3, low_body_weights=(10.0, 5.0), mechanics_fits=False,
                synthetic_check=False)


@dataclass
class Results:
    """Everything the study computed (the report and the files are drawn from it)."""

    config: Config
    norm_rows: list
    summary: list
    conclusions: list
    low_rows: list
    low_ends: dict
    low_summary: list
    mech_rows: list
    findings: list
    fits: list
    mech_fits: list = field(default_factory=list)
    profiles: list = field(default_factory=list)
    beta_rows: list = field(default_factory=list)
    band_rows: list = field(default_factory=list)
    band_checks: list = field(default_factory=list)
    band_fits: dict = field(default_factory=dict)
    synthetic: Optional[tuple] = None
    force_minima: dict = field(default_factory=dict)
