"""Options and output habits shared by the sub-commands: the gait parameters, ``--out``/``--force``,
``--json``, ``--quiet``/``--verbose``, progress lines (a rewritten line on a terminal, a logged line every
:data:`PROGRESS_INTERVAL` seconds elsewhere) and the one JSON printer."""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
import threading
import time
from contextlib import contextmanager
from typing import Any, Callable, Dict, Iterator, List, Optional, TextIO, Tuple

from ..backends import BACKENDS, check_backend_name
from ..exceptions import ParameterError
from ..model import GaitModel, HipSlip, default_model, model_for
from ..gait.homotopy import PROGRESS_INTERVAL  # seconds between two progress lines off a terminal: one interval
from ..parameters import DAMPING_MODELS, Parameters
from ..validation import check_choice, check_count, did_you_mean
from ..vocabulary import ENERGY, SPEED, lookup_parameter, option_of, vocabulary

__all__ = ["add_gait_arguments", "add_model_arguments", "model_from_args", "model_settings", "add_backend_argument", "backend_choice", "add_output_arguments", "add_figure_arguments",
           "figure_output", "add_json_argument", "add_logging_arguments", "gait_inputs", "gait_target",
           "params_from_args", "DefaultText", "option_given", "own_defaults", "progress_printer", "progress_reporter", "progress_bar_text", "elapsed_lines", "command_line", "print_json", "json_printed", "PROGRESS",
           "ProgressState", "PROGRESS_INTERVAL", "LOGGER"]

#: The package's logger: what the package reports (continuation progress, cache rebuilds, progress lines).
LOGGER = logging.getLogger("hipslip_casadi")


def _default(spec: Any, d: Parameters) -> Any:
    """The default of ``spec``'s option: ``d``'s value (in the option's unit), the speed's, or None (the relative
    stiffness: the stiffness's default holds)."""
    if spec.name in _TARGETS:  # exclusive: None tells "not given"; the speed's default applies without either
        return None
    if spec.si_name != spec.name:  # a view in another unit (degrees)
        return round(getattr(d, spec.si_name) / spec.factor, 12)
    return getattr(d, spec.name, None)


class DefaultText(str):
    """The text of a gait option's default (the option not given on the command line): read as given, except
    by a model with its own defaults (:func:`own_defaults`), whose reference gait's value holds instead."""


def option_given(a: argparse.Namespace, name: str) -> bool:
    """Whether the gait option ``name`` (its ``dest``) was given on the command line, not left at its default.

    Parameters
    ----------
    a : argparse.Namespace
        The parsed options of :func:`add_gait_arguments`.
    name : str
        The option's ``dest`` (``"mass"``, ``"landing_angle_deg"``, ``"stiffness"``, ``"speed"``, ...).
    """
    value = getattr(a, name, None)
    return value is not None and not isinstance(value, DefaultText)


def own_defaults(model: GaitModel) -> Optional[Tuple[Parameters, float]]:
    """``(params, energy)`` of the reference gait a model without leg damping (:attr:`GaitModel.undamped`: the
    passive SLIP, the walker) solves from: the defaults of the gait options not given and of the target for
    that model (the package's defaults are the paper's damped runner's, which such a model refuses); None
    for every other model.

    Parameters
    ----------
    model : GaitModel
        The model of ``--model``.
    """
    if not model.undamped:
        return None
    params, energy, _ = model.reference_start("energy")
    return params, energy


#: The two options of the stiffness: one of them, or neither (the default stiffness).
_STIFFNESS_OPTIONS = ("stiffness", "relative_stiffness")
#: The targets of a gait's third equation (:data:`hipslip_casadi.gait.GIVEN`): one of them, or neither (the speed's
#: default).
_TARGETS = ("speed", "energy")


def add_gait_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the gait-parameter options shared by every sub-command (as for ``hipslip solve``) to ``parser``: one
    per quantity of the vocabulary with a command-line ``flag`` (:mod:`hipslip_casadi.vocabulary`), the
    stiffness and the relative stiffness exclusive, the damping model and the model's options."""
    d = Parameters()
    stiff = parser.add_mutually_exclusive_group()
    target = parser.add_mutually_exclusive_group()
    for spec in vocabulary().values():
        if not spec.flag:
            continue
        default = _default(spec, d)
        about = ([] if spec.unit.startswith("(") else [spec.unit]) + ([] if default is None else
                                                                      [f"default {default:g}"])
        if spec.name == "speed":
            about.append(f"default {spec.default:g}")
        help_text = spec.description + (f" ({'; '.join(about)})" if about else "")
        if spec.name in _TARGETS:
            target.add_argument(spec.flag, metavar=spec.metavar, dest=spec.name, help=help_text)
        elif spec.name in _STIFFNESS_OPTIONS:  # exclusive, no default given: Parameters' stiffness holds
            stiff.add_argument(spec.flag, metavar=spec.metavar, dest=spec.name, help=help_text)
        else:
            parser.add_argument(spec.flag, metavar=spec.metavar, default=DefaultText(default), dest=spec.name,
                                help=help_text)
        if spec.name == "damping":
            parser.add_argument("--damping-model", default=None,
                                help=f"the model's damping law, one of {', '.join(DAMPING_MODELS)} (default the "
                                     "model's own, bilinear)")
    add_model_arguments(parser)


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--model NAME|FILE.py:CLASS`` and the repeatable ``--set NAME=VALUE`` (the model's own parameters)
    to ``parser`` (read by :func:`model_from_args` and :func:`params_from_args`)."""
    parser.add_argument("--model", metavar="NAME|FILE.py:CLASS", default=None,
                        help="the gait model: a registered name (hip-slip, the default, swing-leg-retraction, or "
                             "one another package registers under the entry-point group hipslip_casadi.models) or "
                             "path/to/file.py:Class (a GaitModel subclass in that file)")
    parser.add_argument("--set", metavar="NAME=VALUE", action="append", default=None, dest="model_set",
                        help="a parameter of the model's own (e.g. retraction_rate=0.5 for swing-leg-retraction), "
                             "in its unit; repeat for more")


def model_from_args(a: argparse.Namespace) -> GaitModel:
    """The model of ``--model`` (the paper's without it) with the damping law of ``--damping-model`` (its
    option; the model's default without it), loaded once per parsed ``a``; ParameterError naming what was
    tried when it cannot be found."""
    cached = getattr(a, "_model", None)
    if cached is None:
        spec = getattr(a, "model", None)
        law = getattr(a, "damping_model", None)
        options = {} if law is None else {"damping_model": law}
        if spec is None:
            cached = HipSlip(**options) if options else default_model()
        else:
            cached = model_for(spec, **options)
        a._model = cached
    return cached


def model_settings(a: argparse.Namespace, model: GaitModel) -> Dict[str, float]:
    """The model's own parameters of ``--set NAME=VALUE`` (repeatable) as numbers, by canonical name: each NAME
    in any spelling of the vocabulary (:func:`hipslip_casadi.vocabulary.resolve_parameter`), each value
    checked by ``model``'s :class:`~hipslip_casadi.model.ParameterSpec` (ParameterError naming it and its range).

    Parameters
    ----------
    a : argparse.Namespace
        The parsed options of :func:`add_model_arguments`.
    model : GaitModel
        The model of ``--model``.
    """
    own = {spec.name: spec for spec in model.extra_parameters}
    values: Dict[str, float] = {}
    for item in getattr(a, "model_set", None) or ():
        text, sep, value = item.partition("=")
        text = text.strip()
        if not sep or not text:
            raise ParameterError(f"--set takes NAME=VALUE, got {item!r}")
        name = lookup_parameter(text, model)
        if name not in own:
            raise ParameterError(
                f"--set {text}: " + (f"{name} has its own option ({option_of(name)})" if name is not None else
                                     f"{model.name} has no parameter {text!r}{did_you_mean(text, own)}")
                + (f"; its own parameters: {', '.join(own)}" if own else
                   f"; {model.name} has no parameters beyond the six of every model"))
        if name in values:
            raise ParameterError(f"--set {name} is given twice")
        values[name] = own[name].check(value.strip(), text=True)
    return values


def params_from_args(a: argparse.Namespace) -> Parameters:
    """The :class:`Parameters` of the parsed options ``a`` of :func:`add_gait_arguments` (text converted, ranges
    named; ``--set`` of the model of ``--model`` in ``extra``)."""
    vocab = vocabulary()
    model = model_from_args(a)
    own = own_defaults(model)
    common: Dict[str, Any] = {}
    for spec in vocab.values():
        text = getattr(a, spec.name, None)
        if not spec.flag or spec.name in (*_TARGETS, *_STIFFNESS_OPTIONS) or text is None:
            continue
        if own is not None and not option_given(a, spec.name):  # the model's reference gait's value
            common[spec.si_name] = getattr(own[0], spec.si_name)
            continue
        value = spec.check(text, text=True)
        common[spec.si_name] = value * spec.factor
    extra = model_settings(a, model)
    if extra:
        common["extra"] = tuple(extra.items())
    if a.relative_stiffness is not None:
        krel = vocab["relative_stiffness"].check(a.relative_stiffness, text=True)
        return Parameters.from_relative_stiffness(krel, **common)
    if a.stiffness is not None:
        common["stiffness"] = vocab["stiffness"].check(a.stiffness, text=True)
    elif own is not None:
        common["stiffness"] = own[0].stiffness
    return Parameters(**common)


def gait_inputs(args: argparse.Namespace) -> Tuple[Parameters, float]:
    """(Parameters, speed) from the parsed options ``args`` of :func:`add_gait_arguments`; raises ParameterError.

    The command line's text is converted here (numeric text accepted, with the
    parameter's range in the message); the Python API takes numbers only.
    """
    if getattr(args, "energy", None) is not None:
        raise ParameterError("--energy: this command solves at a target speed (--speed); `hipslip solve` and "
                             "`hipslip continue` take a gait of given energy")
    return params_from_args(args), SPEED.check(SPEED.default if args.speed is None else args.speed, text=True)


def gait_target(args: argparse.Namespace) -> Tuple[Parameters, float, str]:
    """(Parameters, target, given) from the parsed options ``args`` of :func:`add_gait_arguments`: the target of
    the gait's third equation, ``--energy`` (J, ``given`` ``"energy"``) or ``--speed`` (m/s, its default
    without either); raises ParameterError naming the option and its range."""
    if getattr(args, "energy", None) is not None:
        return params_from_args(args), ENERGY.check(args.energy, text=True), "energy"
    own = own_defaults(model_from_args(args))
    if own is not None and args.speed is None:  # neither target given: the model's reference gait's energy
        return params_from_args(args), own[1], "energy"
    params, speed = gait_inputs(args)
    return params, speed, "speed"


def add_output_arguments(parser: argparse.ArgumentParser, default: Optional[str], what: str = "results") -> None:
    """Add ``--out DIR`` (``default`` folder, None: write nothing without it) and ``--force`` to ``parser``;
    ``what`` names the results in the help."""
    where = f"default {default}" if default else "nothing is written without it"
    parser.add_argument("--out", metavar="DIR", default=default, help=f"output folder of the {what} ({where})")
    parser.add_argument("--force", action="store_true",
                        help="replace the results in a non-empty --out (without it a non-empty folder is refused)")


def add_figure_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--format`` (a comma list of figure formats) and ``--dpi`` to the ``parser`` of a command that draws
    (read by :func:`figure_output`; the formats and the range are
    :class:`hipslip_casadi.presentation.FigureOutput`'s)."""
    from ..presentation.output import DEFAULT_DPI, DEFAULT_FORMATS, DPI_RANGE, FIGURE_FORMATS

    parser.add_argument("--format", metavar="LIST", default=",".join(DEFAULT_FORMATS), dest="figure_format",
                        help=f"formats of the figures, a comma list of {', '.join(FIGURE_FORMATS)} (default "
                             f"{','.join(DEFAULT_FORMATS)})")
    parser.add_argument("--dpi", metavar="N", default=str(DEFAULT_DPI),
                        help=f"resolution of the PNG figures in dots per inch at their printed size, "
                             f"{DPI_RANGE[0]}-{DPI_RANGE[1]} (default {DEFAULT_DPI})")


def figure_output(args: argparse.Namespace) -> Any:
    """The :class:`~hipslip_casadi.presentation.FigureOutput` of ``--format`` and ``--dpi`` (ParameterError, exit
    2, naming the option and what it accepts).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`add_figure_arguments`.
    """
    from ..presentation.output import FigureOutput

    formats, dpi = getattr(args, "figure_format", None), getattr(args, "dpi", None)
    try:
        if formats is None and dpi is None:
            return FigureOutput()
        return FigureOutput(*(() if formats is None else (formats,)), **({} if dpi is None else {"dpi": dpi}))
    except ParameterError as err:
        text = str(err)
        raise ParameterError("--format" + text[len("formats"):] if text.startswith("formats") else "--" + text) \
            from None


def add_backend_argument(parser: argparse.ArgumentParser, default: Optional[str] = "cvodes",
                         what: str = "") -> None:
    """Add ``--backend`` (one of :data:`hipslip_casadi.backends.BACKENDS`, checked by :func:`backend_choice`).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subparser.
    default : str or None
        Default ``"cvodes"``; None: the command decides, and ``what`` says how in the help.
    what : str
        The default in the help's words when ``default`` is None.
    """
    parser.add_argument("--backend", default=default, metavar="NAME",
                        help=f"{', '.join(BACKENDS[:-1])} or {BACKENDS[-1]}: cvodes the reference, compiled "
                             f"generated C code (faster, needs gcc; benchmarks/bench_continuation.py measures by how "
                             f"much), batched that code on many points at once (a sweep's lines in lock step, "
                             f"benchmarks/bench_sweep.py), or the name of one "
                             f"another package registers under the entry-point group hipslip_casadi.backends; "
                             f"default {what or default}")


def backend_choice(value: str) -> str:
    """``--backend``'s value, one of :func:`hipslip_casadi.backends.backend_names` (ParameterError otherwise):
    the built-in backends and those registered under the entry-point group ``hipslip_casadi.backends``.

    Parameters
    ----------
    value : str
        The option's text.
    """
    return check_backend_name("--backend", value)


def backend_options(backend: str, *, method: Optional[str] = None, steps: Any = None,
                    default_steps: Optional[int] = None) -> Any:
    """The options of ``--backend``'s backend from the flags that belong to one backend (the CLI's choices).

    ``--method`` (KINSOL, Newton, IPOPT) is the CVODES backend's, ``--steps`` (RK6 steps over the stance) the
    compiled backend's and the batched one's; either given for another backend is a ParameterError. A
    registered backend has no flags of its own here: its options are None (its own default).

    Parameters
    ----------
    backend : str
        From :func:`backend_choice`.
    method : str, optional
        ``--method``'s value (None: not given).
    steps : str or int, optional
        ``--steps``'s value (None: not given), 4-1000.
    default_steps : int, optional
        The compiled (and batched) backend's steps when ``--steps`` is not given (None: ``FastOptions()``'s).
    """
    if backend == "cvodes":
        from ..backends.cvodes import METHODS, SolverOptions

        if steps is not None:
            raise ParameterError("--steps applies to the compiled backend only (--backend compiled)")
        if method is None:
            return SolverOptions()
        return SolverOptions(method=check_choice("--method", method, METHODS))
    if method is not None:
        raise ParameterError(f"--method applies to the cvodes backend only, not to {backend!r}")
    if backend not in ("compiled", "batched"):
        if steps is not None:
            raise ParameterError(f"--steps applies to the compiled and batched backends only, not to {backend!r}")
        return None
    from ..backends.compiled import FastOptions

    kind = FastOptions
    if backend == "batched":  # the compiled code's options, and the lanes of a batch (their default)
        from ..backends.batched import BatchedOptions

        kind = BatchedOptions
    if steps is None:
        return kind() if default_steps is None else kind(steps=default_steps)
    return kind(steps=check_count("steps", steps, 4, 1000, text=True))


def add_json_argument(parser: argparse.ArgumentParser, kind: str) -> None:
    """Add ``--json`` to ``parser``: print one JSON object of schema ``kind`` (keys and units: the docs' schema
    reference)."""
    parser.add_argument("--json", action="store_true",
                        help=f"print one JSON object (schema {kind!r}: keys and units in the documentation's "
                             "output schema reference)")


def add_logging_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--quiet`` / ``--verbose`` to ``parser``: the level of the package's log on stderr (default:
    progress and warnings)."""
    g = parser.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", action="store_true", help="print only warnings and errors on stderr")
    g.add_argument("-v", "--verbose", action="store_true", help="also print the package's debug messages")


def command_line(args: argparse.Namespace) -> str:
    """The command line of the parsed ``args`` as given (:func:`hipslip_casadi.provenance.command_text` of their
    ``argv``, else of the process's), for provenance records."""
    from ..provenance import command_text

    return command_text(getattr(args, "argv", None))


def print_json(kind: str, obj: Dict[str, Any], args: argparse.Namespace) -> Dict[str, Any]:
    """Print ``obj`` as one JSON object of schema ``kind``: ``{"kind": kind, **obj, "provenance": ...}``.

    The provenance (the command line of ``args``) is added unless ``obj`` has one already; returns the
    printed dict. ``args`` remembers that its command printed its object (:func:`json_printed`).
    """
    from ..io import json_text
    from ..provenance import provenance

    d = {"kind": kind, **obj}
    if "provenance" not in d:
        d["provenance"] = provenance(command_line(args))
    else:
        d["provenance"] = d.pop("provenance")  # last, as in every object
    print(json_text(d, indent=None), end="")
    args.json_printed = True
    return d


def json_printed(args: argparse.Namespace) -> bool:
    """Whether the command of ``args`` printed its JSON object (:func:`print_json`): a failure after it (a
    continuation that stopped short of ``--to``, a rejected calibration) prints no second object.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    """
    return bool(getattr(args, "json_printed", False))


class ProgressState:
    """Whether a progress line without its newline is on the terminal: the next message starts a new line."""

    def __init__(self) -> None:
        self.line_open = False


#: The process's progress state (the CLI's last message reads it).
PROGRESS = ProgressState()


def progress_reporter(stream: Optional[TextIO] = None, *, interval: Optional[float] = None,
                      redraw: float = 0.1) -> Optional[Callable[[str, bool], None]]:
    """A ``report(text, final)`` callback for progress: None under ``--quiet``.

    Writes to ``stream`` (default stderr). On a terminal the line is redrawn in place (``\\r``, at most every
    ``redraw`` seconds, and the final one), padded over a longer line before it and cut to the terminal's
    width so that it never wraps; elsewhere (a log file, CI) a line is logged every ``interval`` seconds
    (default :data:`PROGRESS_INTERVAL`) on the package's logger, so a long run shows that it is alive.

    Parameters
    ----------
    stream : text stream, optional
        Where the progress goes; default None: stderr. A terminal if its ``isatty()`` says so.
    interval : float, optional
        Seconds between two logged lines off a terminal; default None: :data:`PROGRESS_INTERVAL`.
    redraw : float
        Least seconds between two redraws on a terminal (the final line is always drawn); default 0.1.
    """
    stream = sys.stderr if stream is None else stream
    interval = PROGRESS_INTERVAL if interval is None else interval
    if not LOGGER.isEnabledFor(logging.INFO):
        return None
    tty = stream.isatty()
    state = {"last": time.monotonic() if not tty else 0.0, "drawn": 0}

    def report(text: str, final: bool) -> None:
        now = time.monotonic()
        if tty:
            if not final and now - state["last"] < redraw:
                return
            state["last"] = now
            text = text[:max(shutil.get_terminal_size().columns - 1, 20)]
            stream.write("\r" + text.ljust(int(state["drawn"])) + ("\n" if final else ""))
            stream.flush()
            state["drawn"] = 0 if final else len(text)
            PROGRESS.line_open = not final
        elif now - state["last"] >= interval:
            state["last"] = now
            LOGGER.info("%s", text)

    return report


def progress_bar_text(done: int, total: int, width: int = 30) -> str:
    """``[####......]``: ``done`` of ``total`` as a bar of ``width`` characters (full when ``total`` is 0).

    Parameters
    ----------
    done, total : int
        Finished and all items.
    width : int
        Characters between the brackets; default 30.
    """
    filled = min(width, int(width * done / total)) if total > 0 else width
    return f"[{'#' * filled}{'.' * (width - filled)}]"


def progress_printer(stream: Optional[TextIO] = None) -> Optional[Callable[[int, int, Any, Any], None]]:
    """A ``progress(i, n, case, gait)`` callback for studies on ``stream`` (see :func:`progress_reporter`); None
    under --quiet.

    On a terminal, a bar redrawn in place: ``[####....] i/n case torque, elapsed s (about s left)``; elsewhere
    the line ``[i/n] case torque`` logged every :data:`PROGRESS_INTERVAL` seconds.

    Parameters
    ----------
    stream : text stream, optional
        Where the progress goes; default None: stderr.
    """
    stream = sys.stderr if stream is None else stream
    report = progress_reporter(stream, redraw=0.0)
    if report is None:
        return None
    tty = stream.isatty()
    start = time.monotonic()

    def progress(i: int, n: int, case: Any, gait: Any) -> None:
        key = " ".join(str(k) for k in case.key) if isinstance(case.key, tuple) else str(case.key)
        what = f"torque {gait.torque:8.2f} N m" if hasattr(gait, "torque") else "no gait (recorded)"
        if not tty:
            report(f"[{i:3d}/{n}] {key:<24s} {what}", i == n)
            return
        elapsed = time.monotonic() - start
        left = f", about {elapsed * (n - i) / i:.0f} s left" if 0 < i < n else ""
        report(f"{progress_bar_text(i, n, 20)} {i}/{n} {key} {what}, {elapsed:.0f} s{left}", i == n)

    return progress


#: The clock of the elapsed-time lines (a test puts a fake one here).
_clock: Callable[[], float] = time.monotonic
#: Seconds between two looks at that clock.
_POLL = 0.25


class _Seen(logging.Handler):
    """Notes when the package last logged a progress record (the log's INFO level)."""

    def __init__(self, last: List[float]) -> None:
        super().__init__(logging.INFO)
        self.last = last

    def emit(self, record: logging.LogRecord) -> None:
        if record.levelno == logging.INFO:
            self.last[0] = _clock()


@contextmanager
def elapsed_lines(what: str) -> Iterator[None]:
    """While the block runs: ``WHAT: running, N s elapsed`` logged in every :data:`PROGRESS_INTERVAL` in which no
    other progress line was, off a terminal and without ``--quiet`` (a thread of its own): every command shows it
    is alive when piped, whether or not it reports progress of its own (the command line wraps each in it).

    Parameters
    ----------
    what : str
        What runs, as the line names it (``"study teunissen2007"``, ``"continue"``).
    """
    if not LOGGER.isEnabledFor(logging.INFO) or sys.stderr.isatty():
        yield
        return
    start = _clock()
    last = [start]
    seen = _Seen(last)
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(_POLL):
            now = _clock()
            if now - last[0] >= PROGRESS_INTERVAL:
                LOGGER.info("%s: running, %.0f s elapsed", what, now - start)
                last[0] = now

    LOGGER.addHandler(seen)
    thread = threading.Thread(target=beat, name="hipslip-progress", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        LOGGER.removeHandler(seen)
