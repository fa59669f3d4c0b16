"""The hipslip command line: output, exit codes and one-line errors."""

import json
import os
import subprocess
import sys

import pytest

from hipslip_casadi.cli import main


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_solve_json(capsys):
    code, out, err = run(capsys, "solve", "--json")
    assert code == 0
    d = json.loads(out)
    for key in ("torque", "touchdown_vx", "touchdown_vy", "stance_time", "flight_time", "stride_time",
                "positive_work", "residual", "provenance"):
        assert key in d
    assert d["kind"] == "gait" and d["touchdown_vy"] < 0
    assert d["residual"] <= 1e-9
    assert d["torque"] == pytest.approx(210.24, abs=0.05)


def test_solve_text_and_relative_stiffness(capsys):
    code, out, _ = run(capsys, "solve", "--relative-stiffness", "20", "--gravity", "4.905")
    assert code == 0
    assert "Krel = 20.00" in out and "torque" in out and "verified" in out


def test_solve_linear_and_angle(capsys):
    code, out, _ = run(capsys, "solve", "--damping-model", "linear", "--damping", "1000", "--landing-angle-deg",
                       "66", "--json")
    assert code == 0
    d = json.loads(out)
    assert d["parameters"]["damping_model"] == "linear"
    assert d["touchdown_angle_deg"] < 0


@pytest.mark.parametrize(
    "args, pattern",
    [
        (["solve", "--mass", "-3"], r"mass must be in \(0, 100000\) kg"),
        (["solve", "--mass", "abc"], r"mass must be a real number"),
        (["solve", "--gravity", "0"], r"gravity must be in \(0"),
        (["solve", "--speed", "-1"], r"speed must be in \(0, 100\) m/s"),
        (["solve", "--landing-angle-deg", "95"], r"landing_angle_deg must be in \(0, 90\) deg"),
        (["solve", "--damping-model", "quad"], r"damping_model must be one of bilinear, linear"),
        (["solve", "--stiffness", "1", "--relative-stiffness", "2"], r"not allowed with argument"),
        (["solve", "--relative-stiffness", "-2"], r"relative_stiffness must be in"),
        (["solve", "--bogus"], r"unrecognized arguments"),
        (["study", "nope"], r"study name must be one of .*teunissen2007"),
        (["solve", "--backend", "gpu"], r"backend must be one of cvodes, compiled"),
        ([], r"required"),
    ],
)
def test_invalid_input_exit_2_one_line(capsys, args, pattern):
    import re

    code, out, err = run(capsys, *args)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in err


def test_no_gait_exit_1_one_line(capfd):
    code = main(["solve", "--speed", "1.0"])
    out, err = capfd.readouterr()
    assert code == 1
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err  # CasADi's own diagnostics are captured, not printed
    assert lines[0].startswith("hipslip: no gait found: the gait family could not be followed past speed=")
    # the fold's remedy in command-line words, once; its last error's best residual left to the one of the line
    assert lines[0].count("; start closer to the target (change one parameter at a time, or follow the family with "
                          "hipslip continue); tried: ") == 1
    assert "initial_guess" not in lines[0] and lines[0].count("best residual") == 1


def test_study_out_dir_is_a_file(capsys, tmp_path):
    f = tmp_path / "occupied"
    f.write_text("x")
    code, out, err = run(capsys, "study", "teunissen2007", "--out", str(f))
    assert code == 2
    assert "exists and is not a directory" in err
    assert f.read_text() == "x"


def test_console_script_json(tmp_path):
    """The installed console script, as a user runs it."""
    exe = os.path.join(os.path.dirname(sys.executable), "hipslip")
    cmd = [exe] if os.path.exists(exe) else [sys.executable, "-m", "hipslip_casadi.cli"]
    proc = subprocess.run(cmd + ["solve", "--json", "--mass", "70"], capture_output=True, text=True, cwd=tmp_path,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["parameters"]["mass"] == 70.0
    assert d["residual"] <= 1e-9
    bad = subprocess.run(cmd + ["solve", "--mass", "0"], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1


def test_solve_compiled_backend_agrees(capsys, tmp_path, monkeypatch, c_compiler):
    monkeypatch.setenv("HIPSLIP_CACHE_DIR", str(tmp_path / "cache"))
    code, out, _ = run(capsys, "solve", "--backend", "compiled", "--json")
    assert code == 0
    fast = json.loads(out)
    code, out, _ = run(capsys, "solve", "--json")
    ref = json.loads(out)
    assert fast["solver"] == "compiled" and ref["solver"] == "newton"
    assert fast["torque"] == pytest.approx(ref["torque"], rel=1e-7)


# ------------------------------------------------------------------ CLI habits


def test_version_and_python_dash_m(capsys, tmp_path):
    import hipslip_casadi

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"hipslip-casadi {hipslip_casadi.__version__}"
    proc = subprocess.run([sys.executable, "-m", "hipslip_casadi", "--version"], capture_output=True, text=True,
                          cwd=tmp_path, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == f"hipslip-casadi {hipslip_casadi.__version__}"


@pytest.mark.parametrize("args, pattern", [
    (["solve", "--mas", "70"], r"unrecognized arguments: --mas 70"),  # no abbreviation of --mass
    (["sweep", "--grid", "mass=60,70", "--work", "2"], r"unrecognized arguments: --work"),
    (["study", "teunisen2007"], r"did you mean 'teunissen2007'\?"),
    (["solv"], r"unknown command 'solv'.*did you mean 'solve'\?"),
])
def test_no_abbreviations_and_did_you_mean(capsys, args, pattern):
    import re

    code, out, err = run(capsys, *args)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert re.search(pattern, err), err


def test_a_non_empty_out_is_refused_without_force(capsys, tmp_path):
    (tmp_path / "res").mkdir()
    (tmp_path / "res" / "old.csv").write_text("x\n")
    for argv in (["study", "teunissen2007", "--out", "res"], ["simulate", "--out", "res"],
                 ["continue", "--parameter", "speed", "--to", "3.1", "--out", "res"],
                 ["sweep", "--grid", "mass=60,70", "--out", "res"], ["optimize", "--out", "res"]):
        code, out, err = run(capsys, *argv)
        assert code == 2 and out == "", argv
        assert err == ("hipslip: invalid input: output folder 'res' is not empty (1 entry: old.csv); give --force "
                       "to replace its results, or a new --out\n"), argv
    code, out, err = run(capsys, "simulate", "--strides", "1", "--out", "res", "--force")
    assert code == 0 and (tmp_path / "res" / "strides.csv").exists() and (tmp_path / "res" / "old.csv").exists()


def test_the_log_goes_to_stderr_with_quiet_and_verbose(capsys, monkeypatch):
    import logging
    import types

    import hipslip_studies

    def study(out, progress=None, command=None, figure_output=None):
        log = logging.getLogger("hipslip_casadi.example")
        log.debug("a detail")
        log.info("a progress line")
        log.warning("hipslip-casadi: a warning")
        return []

    monkeypatch.setattr(hipslip_studies, "STUDIES", {"fake": "fake"})
    monkeypatch.setattr(hipslip_studies, "load", {"fake": types.SimpleNamespace(run=study)}.__getitem__)
    assert main(["study", "fake", "--out", "a"]) == 0
    assert capsys.readouterr().err == "hipslip: progress: a progress line\nhipslip: warning: a warning\n"
    assert main(["study", "fake", "--out", "b", "--quiet"]) == 0
    assert capsys.readouterr().err == "hipslip: warning: a warning\n"
    assert main(["study", "fake", "--out", "c", "--verbose"]) == 0
    assert capsys.readouterr().err.startswith("hipslip: debug: a detail\n")
    assert main(["study", "fake", "--out", "d", "-q", "-v"]) == 2  # one or the other
    assert not logging.getLogger("hipslip_casadi").handlers  # removed after the command


def test_progress_lines_are_logged_when_stderr_is_not_a_terminal(capsys, monkeypatch):
    """A study in a log or CI: a progress line every PROGRESS_INTERVAL seconds (0 here), never a \\r line."""
    import types

    import hipslip_studies
    from hipslip_casadi.commands import arguments

    def study(out, progress=None, command=None, figure_output=None):
        if progress is None:  # --quiet
            return []
        case = types.SimpleNamespace(key=("100/50", "k=10kN/m"))
        for i in (1, 2):
            progress(i, 2, case, types.SimpleNamespace(torque=200.0 + i))
        return []

    monkeypatch.setattr(arguments, "PROGRESS_INTERVAL", 0.0)
    monkeypatch.setattr(hipslip_studies, "STUDIES", {"fake": "fake"})
    monkeypatch.setattr(hipslip_studies, "load", {"fake": types.SimpleNamespace(run=study)}.__getitem__)
    assert main(["study", "fake", "--out", "a"]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err and err.splitlines() == [
        "hipslip: progress: [  1/2] 100/50 k=10kN/m          torque   201.00 N m",
        "hipslip: progress: [  2/2] 100/50 k=10kN/m          torque   202.00 N m"]
    assert main(["study", "fake", "--out", "b", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_messages_use_cli_words_and_one_best_residual():
    from hipslip_casadi import NonConvergenceError
    from hipslip_casadi.cli import cli_message
    from hipslip_casadi.exceptions import Remedy

    inner = NonConvergenceError("rootfinder failed", tried="kinsol", best_residual=3e-4)
    err = NonConvergenceError("the gait family could not be followed past speed=1.5", last_error=inner,
                              remedy=Remedy("closer_start"), tried="12 steps", best_residual=1e-5)
    assert str(err).count("best residual") == 2 and "initial_guess" in str(err)
    text = cli_message(err)
    assert text.count("best residual") == 1 and text.endswith("best residual 1e-05")
    assert "initial_guess" not in text and "hipslip continue" in text
