"""Failures as data and feedback on stderr: with ``--json`` a failed command prints one object of schema
``"error"`` (beside its one line on stderr and its exit code), a calibration the data reject prints its fit
with ``accepted: false``, ``hipslip study`` reports progress when piped, ``--verbose`` shows the solves."""

from __future__ import annotations

import json
import logging
import threading
import types

import jsonschema
import pytest

from hipslip_casadi import schema
from hipslip_casadi.calibration import CalibrationTarget, TargetPoint
from hipslip_casadi.cli import PROGRESS_PREFIX, main
from hipslip_casadi.exceptions import ContinuationError, TargetOutOfReachError
from hipslip_casadi.json_schema import json_schema


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _error_object(out, err, code):
    """The one JSON object on stdout: valid under the registry and the exported JSON Schema, its message the
    one line on stderr, its exit code the command's."""
    d = json.loads(out)
    assert out.count("\n") == 1, out  # one object on one line
    assert schema.problems("error", d) == []
    jsonschema.validate(d, json_schema("error"), cls=jsonschema.Draft202012Validator)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert d["kind"] == "error" and d["message"] == lines[0] and d["exit_code"] == code
    return d


def test_a_failed_solve_prints_its_error_as_json(capsys):
    code, out, err = _run(capsys, "solve", "--speed", "1.0", "--json")
    assert code == 1
    d = _error_object(out, err, code)
    assert d["error_type"] == "NonConvergenceError" and d["message"].startswith("hipslip: no gait found: ")
    assert d["remedy"] == "closer_start" and "continuation steps" in d["tried"]
    assert 0 < d["best_residual"] < 1 and d["best"] is None
    assert d["provenance"]["command"] == "hipslip solve --speed 1.0 --json"


def test_without_json_a_failure_prints_nothing_on_stdout(capsys):
    code, out, err = _run(capsys, "solve", "--speed", "abc")
    assert code == 2 and out == "" and err.count("\n") == 1


@pytest.mark.parametrize("argv, error_type, words", [
    (["solve", "--speed", "abc", "--json"], "ParameterError", "speed must be a real number in (0, 100) m/s"),
    (["solve", "--json", "--no-such-option"], "UsageError", "unrecognized arguments: --no-such-option"),
    (["study", "nope", "--json"], "ParameterError", "study name must be one of"),
])
def test_an_input_error_prints_its_error_as_json(capsys, argv, error_type, words):
    code, out, err = _run(capsys, *argv)
    assert code == 2
    d = _error_object(out, err, code)
    assert d["error_type"] == error_type and words in d["message"]
    assert d["tried"] == "" and d["best_residual"] is None and d["remedy"] is None and d["best"] is None


def test_a_continuation_failure_gives_its_last_verified_gait(capsys, monkeypatch):
    import hipslip_casadi.commands.continue_ as command

    def fail(start, *args, **kwargs):
        raise ContinuationError("no continuation step succeeded from landing_angle = 1.13446 rad",
                                tried="12 steps down to 1e-06")

    monkeypatch.setattr(command, "continue_gait", fail)
    code, out, err = _run(capsys, "continue", "--parameter", "landing-angle-deg", "--to", "70", "--json", "--out",
                          "unused")
    assert code == 1
    d = _error_object(out, err, code)
    assert d["error_type"] == "ContinuationError" and d["tried"] == "12 steps down to 1e-06"
    assert schema.problems("gait", d["best"]) == [] and d["best"]["parameters"]["landing_angle_deg"] == 65  # the start


def test_a_calibration_out_of_reach_gives_its_best_point(capsys, monkeypatch):
    """No fit (the edge of the gait family): the error object, its best point the error's values and chi^2."""
    import hipslip_casadi.commands.calibrate as command

    def fail(*args, **kwargs):
        raise TargetOutOfReachError("the fit runs into the end of the gait family", tried="free relative_stiffness",
                                    best_chi_square=42.5, best_values={"relative_stiffness": 150.0})

    monkeypatch.setattr(command, "calibrate", fail)
    code, out, err = _run(capsys, "calibrate", "--to", "teunissen2007", "--json")
    assert code == 1
    d = _error_object(out, err, code)
    assert d["error_type"] == "TargetOutOfReachError"
    assert d["best"] == {"chi_square": 42.5, "values": {"relative_stiffness": 150.0}}


#: Values no Krel gives within their uncertainty (tests/test_calibration.py), and its best fit (Krel = 78.3):
#: the fit starts there, so that it takes one iteration.
IMPOSSIBLE = CalibrationTarget("impossible", (TargetPoint("100/50", 1.0, 0.5, 10.0, 2.0),
                                              TargetPoint("130/130", 1.3, 1.0, 200.0, 3.0)), "test")
BEST_KREL = 78.34269638775064


def test_a_calibration_the_data_reject_prints_its_fit_not_accepted(capsys, monkeypatch):
    import hipslip_casadi.commands.calibrate as command

    monkeypatch.setattr(command, "TARGETS", {"impossible": lambda: IMPOSSIBLE})
    code, out, err = _run(capsys, "calibrate", "--to", "impossible", "--json", "--start",
                          f"relative_stiffness={BEST_KREL!r}")
    assert code == 1
    d = json.loads(out)
    assert schema.problems("calibration", d) == []
    jsonschema.validate(d, json_schema("calibration"), cls=jsonschema.Draft202012Validator)
    assert d["kind"] == "calibration" and d["accepted"] is False
    assert d["rejected_because"].startswith("the best fit misses the target: chi-square")
    assert d["p_value"] < 1e-3 and d["values"]["relative_stiffness"] == pytest.approx(BEST_KREL, rel=1e-4)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hipslip: error: the best fit misses the target"), err


# ------------------------------------------------------------------ feedback


class _FakeClock:
    def __init__(self):
        self.now = 1000.0

    def __call__(self):
        return self.now


class _Elapsed(logging.Handler):
    """Sets ``logged`` when an elapsed-time line is logged."""

    def __init__(self):
        super().__init__()
        self.logged = threading.Event()

    def emit(self, record):
        if "elapsed" in record.getMessage():
            self.logged.set()


def _fake_elapsed_clock(monkeypatch):
    """The elapsed-time lines' clock made a fake one (polled every 10 ms), and a handler noting their lines."""
    import hipslip_casadi.commands.arguments as arguments

    clock = _FakeClock()
    monkeypatch.setattr(arguments, "_clock", clock)
    monkeypatch.setattr(arguments, "_POLL", 0.01)
    seen = _Elapsed()
    logging.getLogger("hipslip_casadi").addHandler(seen)
    return clock, seen.logged, seen


def test_a_study_without_progress_of_its_own_reports_elapsed_time_when_piped(capsys, tmp_path, monkeypatch):
    """A study that calls no progress: ``hipslip study`` logs the time elapsed every interval of the (fake)
    clock in which nothing else was logged; the study waits for the line, so no real time is measured."""
    from hipslip_casadi.io import write_files
    import hipslip_studies

    clock, logged, seen = _fake_elapsed_clock(monkeypatch)

    def run(out, progress=None, command=None, figure_output=None):
        clock.now += 12.0  # two intervals with nothing logged
        assert logged.wait(30.0), "no progress line while the study ran"
        return write_files(out, {"t.csv": "a\n"})

    monkeypatch.setattr(hipslip_studies, "STUDIES", {"fake": "fake"})
    monkeypatch.setattr(hipslip_studies, "load", {"fake": types.SimpleNamespace(run=run)}.__getitem__)
    monkeypatch.chdir(tmp_path)
    try:
        code, out, err = _run(capsys, "study", "fake", "--out", "res")
    finally:
        logging.getLogger("hipslip_casadi").removeHandler(seen)
    assert code == 0, err
    lines = err.strip().splitlines()
    assert lines and lines[0] == PROGRESS_PREFIX + "study fake: running, 12 s elapsed", err
    assert out.strip() == str(tmp_path / "res" / "t.csv")

    logged.clear()  # --quiet: no line, and no thread waiting to write one
    monkeypatch.setattr(hipslip_studies, "load", {"fake": types.SimpleNamespace(
        run=lambda out, progress=None, command=None, figure_output=None: write_files(out, {"t.csv": "a\n"}))}.__getitem__)
    code, out, err = _run(capsys, "study", "fake", "--out", "quiet", "--quiet")
    assert code == 0 and err == ""


def test_every_command_reports_elapsed_time_when_piped(capsys, monkeypatch):
    """Not only studies: any command (here a calibration that logs nothing of its own) logs the time elapsed in
    every interval of the (fake) clock in which nothing else was logged."""
    import hipslip_casadi.commands.calibrate as calibrate

    clock, logged, seen = _fake_elapsed_clock(monkeypatch)

    def run(args):
        clock.now += 6.0
        assert logged.wait(30.0), "no progress line while the command ran"
        return 0

    monkeypatch.setattr(calibrate, "run", run)
    try:
        code, out, err = _run(capsys, "calibrate", "--to", "teunissen2007")
    finally:
        logging.getLogger("hipslip_casadi").removeHandler(seen)
    assert code == 0 and err.strip().splitlines()[0] == PROGRESS_PREFIX + "calibrate: running, 6 s elapsed", err


def test_verbose_shows_each_solve_and_continuation_step(capsys):
    code, out, err = _run(capsys, "solve", "--speed", "3.3", "--verbose")
    assert code == 0, err
    debug = [ln for ln in err.splitlines() if ln.startswith("hipslip: debug: ")]
    solves = [ln for ln in debug if ln.startswith("hipslip: debug: newton solve: converged in ")]
    assert solves and all(" iterations, residual " in ln for ln in solves), err
    assert any("continuation" in ln and " iterations, residual " in ln for ln in debug), err
    assert any(ln.startswith("hipslip: debug: Newton's method iteration 1: residual ") for ln in debug), err
    code, out, err = _run(capsys, "solve", "--speed", "3.3")  # without --verbose: none
    assert code == 0 and "debug" not in err


def test_a_log_line_inside_a_capture_of_casadis_stderr_reaches_the_user(capfd, monkeypatch):
    """A progress record logged while CasADi's diagnostics are captured (file descriptor 2 and sys.stderr
    pointed elsewhere: every solve) is shown, and what CasADi printed there is not."""
    import os

    from hipslip_casadi.commands import solve
    from hipslip_casadi.exceptions import NonConvergenceError
    from hipslip_casadi.quiet import captured_stderr

    def solving(*args, **kwargs):
        with captured_stderr():
            os.write(2, b"CasADi's diagnostics\n")
            logging.getLogger("hipslip_casadi.gait.homotopy").info("continuation: %.1f%% of the way", 50.0)
        raise NonConvergenceError("no gait here")

    monkeypatch.setattr(solve, "solve_gait", solving)
    assert main(["solve"]) == 1
    out, err = capfd.readouterr()
    assert err == (PROGRESS_PREFIX + "continuation: 50.0% of the way\n"
                   "hipslip: no gait found: no gait here\n") and out == ""
