"""Hybrid gait models: the paper's Hip-Actuated SLIP and its variants.

* :class:`GaitModel` -- what a model defines (parameters, stance, events, flight);
* :class:`HipSlip` -- the paper's model (eqs 1-15, :mod:`hipslip_casadi.dynamics`);
* :class:`SwingLegRetraction` -- the paper's model with the leg rotating in flight
  (Seyfarth et al. 2003).

``default_model()`` is the paper's. A model not in the package is a subclass
(``examples/progressive_spring.py``); :func:`register_model` makes it known to
:func:`model_from_dict`, which rebuilds the model stored with a result, and
:func:`model_for` finds one by a registered name (the package's, this process's
or another package's entry point under ``hipslip_casadi.models``) or by
``path/to/file.py:Class`` (:mod:`hipslip_casadi.model.registry`).
"""

from __future__ import annotations

from typing import Any, Dict, Optional

from ..exceptions import ParameterError
from .base import CORE_PARAMETERS, GaitModel, ParameterSpec, SymbolicParameters
from .phased import Phase, PhasedModel
from .hipslip import HipSlip
from .registry import ENTRY_POINT_GROUP, model_class, model_for, register_model, registered_models
from .passive import PassiveSlip
from .retraction import SwingLegRetraction
from .walking import GEYER_2006, SpringMassWalking

__all__ = [
    "GaitModel",
    "HipSlip",
    "SwingLegRetraction",
    "PassiveSlip",
    "SpringMassWalking",
    "Phase",
    "PhasedModel",
    "GEYER_2006",
    "ParameterSpec",
    "SymbolicParameters",
    "CORE_PARAMETERS",
    "default_model",
    "register_model",
    "registered_models",
    "model_class",
    "model_for",
    "ENTRY_POINT_GROUP",
    "model_from_dict",
    "stored_model",
    "check_model",
]

_DEFAULT = HipSlip()

for _cls in (HipSlip, SwingLegRetraction, PassiveSlip, SpringMassWalking):
    register_model(_cls)


def default_model() -> GaitModel:
    """The paper's model, :class:`HipSlip`."""
    return _DEFAULT


def check_model(model: Optional[GaitModel]) -> GaitModel:
    """``model`` if it is a GaitModel, the paper's model for None; ParameterError otherwise."""
    if model is None:
        return _DEFAULT
    if not isinstance(model, GaitModel):
        raise ParameterError(f"model must be a hipslip_casadi.model.GaitModel, got {type(model).__name__}")
    return model


def stored_model(model: GaitModel) -> Optional[Dict[str, Any]]:
    """The model record stored with a result beside its damping law (which the ``parameters`` record and a
    sweep's spec hold as ``damping_model``): None for the paper's :class:`HipSlip` of either law, as files
    have always been written, else :meth:`GaitModel.to_dict`.

    Parameters
    ----------
    model : GaitModel
        The model of the result.
    """
    return None if model == HipSlip(damping_model=model.damping_model) else model.to_dict()


def model_from_dict(d: Any, *, folder: Optional[str] = None, damping_model: Optional[str] = None) -> GaitModel:
    """The model stored with a result (:meth:`GaitModel.to_dict`): from its ``source`` when recorded, else
    from its registered name (:func:`model_for`).

    Parameters
    ----------
    d : dict or None
        ``{"name": ..., **options, "source": ...}`` as :meth:`GaitModel.to_dict` writes it; None: the paper's
        model. A model that cannot be found or loaded raises ParameterError naming it and why.
    folder : str, optional
        Where a relative file ``source`` is also looked for, after the current folder (the result file's
        folder).
    damping_model : str, optional
        The damping law recorded beside the model (``parameters.damping_model`` of a saved gait, a sweep
        spec's ``damping_model``): the model's option when ``d`` has none (files written before the law
        became a model option); ParameterError when ``d`` records another.
    """
    if d is None:
        return _DEFAULT if damping_model in (None, _DEFAULT.damping_model) else HipSlip(damping_model=damping_model)
    if not isinstance(d, dict) or not isinstance(d.get("name"), str):
        raise ParameterError(f"a stored model is a dict with a 'name', got {d!r}")
    options = {k: v for k, v in d.items() if k not in ("name", "source")}
    if damping_model is not None:
        if options.setdefault("damping_model", damping_model) != damping_model:
            raise ParameterError(f"the stored model has damping_model {options['damping_model']!r} but its "
                                 f"parameters record {damping_model!r}")
    source = d.get("source")
    model = model_for(source if source is not None else d["name"], folder=folder, **options)
    if model.name != d["name"]:
        raise ParameterError(f"model {source!r} is {model.name!r}, not the stored {d['name']!r}")
    model.source = source  # as stored: a result read back writes what it was written with
    return model
