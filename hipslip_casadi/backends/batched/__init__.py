"""The batched backend: the compiled statement of the gait equations mapped over lanes, Newton on arrays, lines
of gaits in lock step, every gait verified as a single compiled gait.

* :mod:`.mapped` -- the compiled statement's Newton and residual functions mapped over lanes, built by the
  compiled backend's build;
* :mod:`.lanes` -- Newton's method on arrays, each lane on its own;
* :mod:`.line` -- lines of gaits in lock-step chunks, with a predictor along each line;
* :mod:`.backend` -- :class:`BatchedOptions`, :class:`BatchedBackend`, :func:`batched_backend`, :func:`solve_line`.
"""

from .backend import BatchedBackend, BatchedOptions, batched_backend, solve_line
from .lanes import LaneSolution, newton_lanes
from .line import LinePoint, LineSolution
from .mapped import MappedFunctions, mapped_functions

__all__ = ["BatchedOptions", "BatchedBackend", "batched_backend", "solve_line", "LaneSolution", "newton_lanes",
           "LinePoint", "LineSolution", "MappedFunctions", "mapped_functions"]
