"""Finding a model by what a user typed: a registered name or a ``path/to/file.py:Class``.

* a name: the package's own models (``hip-slip`` -- also ``hipslip``, its stored
  name -- and ``swing-leg-retraction``, found
  without installation metadata), a class made known in this process with
  :func:`register_model`, or one another package declares under the entry-point
  group :data:`ENTRY_POINT_GROUP` (``hipslip_casadi.models``; the entry point
  names a GaitModel subclass, e.g. ``my-leg = my_package.legs:MyLeg``);
* ``path/to/file.py:Class``: the file is loaded by its path (once per resolved
  path: loading it again gives the same class) and ``Class`` is a GaitModel
  subclass in it.

The text is the model's *source*: :func:`model_for` records it on the model it
builds (:attr:`GaitModel.source`) when the model's name does not find it again
(a file, an entry point named otherwise than its model), and a saved gait stores
it with the model's name and options (:meth:`GaitModel.to_dict`), so ``hipslip
check`` can load the model again. A relative file path is looked up in the current folder, then in the
``folder`` given (``hipslip check`` gives the JSON file's folder).
"""

from __future__ import annotations

import copyreg
import hashlib
import importlib.util
import os
import sys
from typing import Any, Dict, Optional, Sequence, Tuple, Type

from ..exceptions import ParameterError
from ..validation import did_you_mean
from .base import GaitModel

__all__ = ["ENTRY_POINT_GROUP", "register_model", "registered_models", "model_class", "model_for"]

#: The entry-point group other packages declare their models under (each entry point names a GaitModel subclass).
ENTRY_POINT_GROUP = "hipslip_casadi.models"

_REGISTRY: Dict[str, Type[GaitModel]] = {}
#: Other names of registered models (the command line's spelling of the paper's model).
_ALIASES = {"hip-slip": "hipslip"}
#: Modules loaded from files, by resolved path (a file loaded twice gives the same classes).
_FILES: Dict[str, Any] = {}


def register_model(cls: Type[GaitModel]) -> Type[GaitModel]:
    """Make a model class known by its ``name`` (to :func:`model_for` and to
    :func:`hipslip_casadi.model.model_from_dict`); usable as a class decorator.

    Parameters
    ----------
    cls : type
        A :class:`GaitModel` subclass (ParameterError otherwise).
    """
    if not (isinstance(cls, type) and issubclass(cls, GaitModel)):
        raise ParameterError(f"register_model takes a GaitModel subclass, got {cls!r}")
    _REGISTRY[cls.name] = cls
    return cls


def _entry_points() -> Dict[str, Any]:
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def registered_models() -> Sequence[str]:
    """The model names :func:`model_for` knows: those registered in this process (the package's own first
    among them) and those declared under the entry-point group :data:`ENTRY_POINT_GROUP`, sorted."""
    return tuple(sorted(set(_REGISTRY) | set(_ALIASES) | set(_entry_points())))


def _checked_class(obj: Any, what: str) -> Type[GaitModel]:
    if not (isinstance(obj, type) and issubclass(obj, GaitModel)):
        raise ParameterError(f"model {what}: {obj!r} is not a hipslip_casadi.model.GaitModel subclass")
    return obj


def _from_file(spec: str, folder: Optional[str]) -> Type[GaitModel]:
    path, _, name = spec.rpartition(":")
    if not name.isidentifier():
        raise ParameterError(f"model {spec!r}: give a file model as path/to/file.py:ClassName")
    tried = [path] if os.path.isabs(path) else [os.path.abspath(path)] + (
        [os.path.abspath(os.path.join(folder, path))] if folder is not None else [])
    found = next((p for p in tried if os.path.isfile(p)), None)
    if found is None:
        raise ParameterError(f"model {spec!r}: no file {path!r} (looked for {' and '.join(map(repr, tried))})")
    real = os.path.realpath(found)
    module = _FILES.get(real)
    if module is None:
        mod_name = "hipslip_model_" + hashlib.sha1(real.encode()).hexdigest()[:12]
        loader_spec = importlib.util.spec_from_file_location(mod_name, real)
        if loader_spec is None or loader_spec.loader is None:
            raise ParameterError(f"model {spec!r}: {found!r} cannot be loaded as a Python module")
        module = importlib.util.module_from_spec(loader_spec)
        sys.modules[mod_name] = module  # dataclasses and pickling find the module by name
        try:
            loader_spec.loader.exec_module(module)
        except Exception as err:  # the user's file: any error in it is reported in one line
            del sys.modules[mod_name]
            raise ParameterError(f"model {spec!r}: loading {found!r} failed ({type(err).__name__}: {err})") from None
        _FILES[real] = module
        for obj in list(vars(module).values()):  # its models pickle by file path (sweep workers load the file)
            if isinstance(obj, type) and issubclass(obj, GaitModel) and obj.__module__ == mod_name:
                copyreg.pickle(obj, _reduce_file_model)
    if not hasattr(module, name):
        classes = sorted(k for k, v in vars(module).items() if isinstance(v, type) and issubclass(v, GaitModel)
                         and v.__module__ == module.__name__)
        raise ParameterError(f"model {spec!r}: {found!r} defines no {name!r}{did_you_mean(name, classes)}"
                             + (f" (its models: {', '.join(classes)})" if classes else " (it defines no GaitModel)"))
    return _checked_class(getattr(module, name), repr(spec))


def _reduce_file_model(model: GaitModel) -> Tuple[Any, ...]:
    """Pickle a model of a file loaded by :func:`_from_file` as (file, class, options, source): another process
    (a sweep worker) has no module of that name until it loads the file."""
    path = sys.modules[type(model).__module__].__file__
    return _rebuild_file_model, (path, type(model).__qualname__, model.options(), model.source)


def _rebuild_file_model(path: str, name: str, options: Dict[str, Any], source: Optional[str]) -> GaitModel:
    model = _from_file(f"{path}:{name}", None)(**options)
    model.source = source
    return model


def model_class(spec: str, *, folder: Optional[str] = None) -> Type[GaitModel]:
    """The GaitModel subclass named by ``spec``; ParameterError naming what was tried.

    Parameters
    ----------
    spec : str
        A registered name (see :func:`registered_models`) or ``path/to/file.py:Class``.
    folder : str, optional
        Where a relative file path is also looked for, after the current folder (default: only there).
    """
    if not isinstance(spec, str) or not spec:
        raise ParameterError(f"a model is a registered name or path/to/file.py:Class, got {spec!r}")
    if ":" in spec and spec.rpartition(":")[0].endswith(".py"):
        return _from_file(spec, folder)
    if _ALIASES.get(spec, spec) in _REGISTRY:
        return _REGISTRY[_ALIASES.get(spec, spec)]
    found = _entry_points().get(spec)
    if found is None:
        known = registered_models()
        raise ParameterError(f"unknown model {spec!r}{did_you_mean(spec, known)}; known: {', '.join(known)} (or "
                             f"give path/to/file.py:Class, or register one under the entry-point group "
                             f"{ENTRY_POINT_GROUP})")
    try:
        obj = found.load()
    except Exception as err:  # another package's code: its import error is reported in one line
        raise ParameterError(f"model {spec!r}: its entry point {found.value!r} does not load "
                             f"({type(err).__name__}: {err})") from None
    return _checked_class(obj, f"{spec!r} (entry point {found.value!r})")


def model_for(spec: Any, *, folder: Optional[str] = None, **options: Any) -> GaitModel:
    """The model ``spec`` names, built with ``options``, its source recorded (:attr:`GaitModel.source`) unless
    the model's own name is the source (a name stored with a result finds it again).

    The source is metadata, not part of the model's :meth:`~GaitModel.key`: the backends' caches share the
    equations of equal models, so a gait of a file model records the spelling of its path first solved in
    the process.

    Parameters
    ----------
    spec : str or GaitModel
        A registered name, ``path/to/file.py:Class`` or a GaitModel (returned as it is).
    folder : str, optional
        Where a relative file path is also looked for (see :func:`model_class`).
    **options
        The model class's constructor arguments (its :meth:`GaitModel.options`).
    """
    if isinstance(spec, GaitModel):
        if options:
            raise ParameterError("model options apply to a model named by text, not to a GaitModel instance")
        return spec
    cls = model_class(spec, folder=folder)
    try:
        model = cls(**options)
    except TypeError as err:
        raise ParameterError(f"{spec!r} does not take the options {', '.join(map(repr, options))} ({err})") from None
    if _ALIASES.get(spec, spec) != model.name:  # a file, or an entry point named otherwise than its model
        model.source = spec
    return model
