"""The documentation: the site builds with warnings as errors, its tutorial and examples run, the
docstrings document every argument, and the exit-code table is the CLI's."""

import importlib
import inspect
import json
import os
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _sphinx_available():
    try:
        import myst_parser  # noqa: F401
        import sphinx  # noqa: F401
    except ImportError:
        if os.environ.get("CI"):  # CI installs the test extra: the docs must build there
            raise
        return False
    return True


@pytest.mark.skipif(not _sphinx_available(), reason="sphinx and myst-parser (the test extra) are not installed")
def test_docs_build_nitpicky_with_warnings_as_errors(tmp_path):
    """``sphinx -n -W``: every cross-reference resolves and any warning fails the build (all of them
    listed: ``--keep-going``)."""
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-n", "-W", "--keep-going", "-q", "-b", "html",
                           "-w", str(tmp_path / "warnings.txt"), str(ROOT / "docs"), str(tmp_path / "html")],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, (tmp_path / "warnings.txt").read_text() + proc.stdout + proc.stderr
    assert (tmp_path / "warnings.txt").read_text() == ""
    conf = (ROOT / "docs" / "conf.py").read_text()
    assert re.search(r"^nitpicky = True$", conf, re.M) and "suppress_warnings" not in conf
    html = {p.name: p.read_text(encoding="utf-8") for p in (tmp_path / "html").glob("*.html")}
    assert {"index.html", "tutorial.html", "schema.html", "exit-codes.html", "api.html", "model.html",
            "architecture.html", "getting-started.html", "examples.html"} <= set(html)
    # the examples page shows the committed figures (copied into the site)
    assert html["examples.html"].count("<img") >= 5
    assert {"fig3.png", "bifurcation.png"} <= {p.name for p in (tmp_path / "html" / "_images").iterdir()}
    # the generated pages: every schema and every exit code, and the API from the docstrings
    from hipslip_casadi import schema
    from hipslip_casadi.cli import EXIT_CODES

    for name in schema.all_schemas():  # the studies' tables too: each study registers its own
        assert name in html["schema.html"], name
    assert "landing_angle_deg" in html["schema.html"] and "N m" in html["schema.html"]
    for code in EXIT_CODES:
        assert f"<td><p>{code}</p></td>" in html["exit-codes.html"], code
    assert "solve_gait" in html["api.html"] and "check_gaits" in html["api.html"]
    howto = {p.name for p in (tmp_path / "html" / "howto").glob("*.html")}
    from hipslip_casadi.commands import COMMANDS

    assert {f"{c}.html" for c in COMMANDS} <= howto


def _page_code(page):
    """The Python a Markdown page shows, in order: its ``literalinclude`` blocks (read with Sphinx's
    ``start-at``/``start-after``/``end-before`` rules) and its ``python`` code blocks."""
    text = page.read_text(encoding="utf-8")
    code = []
    for m in re.finditer(r"^```\{literalinclude\} (\S+)\n((?::[^\n]*\n)*)```|^```python\n(.*?)^```", text, re.M | re.S):
        if m.group(3) is not None:
            code.append(m.group(3))
            continue
        options = dict(re.findall(r"^:([\w-]+): *(.*)$", m.group(2), re.M))
        options = {k: v.strip().strip('"') for k, v in options.items()}
        lines = (page.parent / m.group(1)).read_text(encoding="utf-8").splitlines(keepends=True)
        for key in ("start-at", "start-after"):
            if key in options:
                i = next(i for i, line in enumerate(lines) if options[key] in line)
                lines = lines[i + (key == "start-after"):]
        if "end-before" in options:
            lines = lines[:next(i for i, line in enumerate(lines) if options["end-before"] in line)]
        code.append("".join(lines))
    return code


def test_tutorial_page_code_runs_as_shown_and_reproduces_fig_3(tmp_path, monkeypatch, capsys):
    """The tutorial's code exactly as the page shows it (imports, the four steps, ``main`` and the
    call on the four conditions of Fig 3: 16 gaits), pasted in order into a fresh namespace."""
    page = ROOT / "docs" / "tutorial.md"
    blocks = _page_code(page)
    assert len(blocks) == 7 and blocks[0].startswith("from __future__") and "import" in blocks[0]
    script = (ROOT / "examples" / "teunissen_tutorial.py").read_text(encoding="utf-8")
    assert all(b in script for b in blocks[:-1])  # every literalinclude found its text
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "tutorial_page"}
    exec(compile("".join(blocks), str(page), "exec"), namespace)
    rows = namespace["rows"]
    assert len(rows) == 16 and Path("fig3.png").stat().st_size > 10_000
    assert "wrote fig3.png" in capsys.readouterr().out
    for r in rows:
        assert abs(r["percent_positive_work"] - r["paper_percent_positive_work"]) < 1.5, r
        assert abs(r["torque"] / r["paper_torque"] - 1) < 0.06, r  # the few-percent torque gap of the report
    nominal = [r for r in rows if r["condition"] == "100/100"]
    assert all(r["percent_positive_work"] == 100.0 for r in nominal)
    assert not re.search(r"^%", page.read_text(encoding="utf-8"), re.M)  # MyST reads such a line as a comment


#: The marker of a block of commands the suite runs as written (on any page).
RUN_MARKER = "<!-- run by tests/test_docs.py, line by line in an empty folder -->"
#: The marker of a page's Python block the suite runs as written, after the page's marked commands and in
#: their folder (so it may read what they wrote); ``test_*`` functions it defines are called.
PYTHON_MARKER = "<!-- run by tests/test_docs.py after the page's commands, in their folder -->"
#: Every other code block says who runs it (``<!-- run by tests/test_NAME.py ...``: that file names the page)
#: or why nothing does (``<!-- not run by the tests: REASON -->``, the reason also said on the page).
OTHER_MARKER = re.compile(r"<!-- (run by (tests/test_\w+\.py)\b.*|not run by the tests: \S.*) -->$")
DOCS = ROOT / "docs"


def _pages():
    """Every Markdown page of the site, by its path under docs/."""
    return sorted(p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md") if "_build" not in p.parts)


def _code_blocks(page):
    """(marker line or "", language, code) of every ``bash`` and ``python`` block of ``page``."""
    text = (DOCS / page).read_text(encoding="utf-8")
    for m in re.finditer(r"^```(bash|python)\n(.*?)^```", text, re.M | re.S):
        before = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        yield (before if before.startswith("<!--") else ""), m.group(1), m.group(2)


def _marked_commands():
    """(page, line) of every command in a marked block of the pages."""
    for page in _pages():
        for marker, language, code in _code_blocks(page):
            if marker == RUN_MARKER and language == "bash":  # a line ending in a backslash goes on, as in a shell
                yield from ((page, line) for line in code.replace("\\\n", " ").splitlines() if line.strip())


def test_every_code_block_is_run_or_says_why_not():
    """Each page's commands and Python are run by a test (this file's runner below, or the test file its
    marker names, which names the page), or the page says why not; every how-to page but the studies' (each
    study takes half a minute or more) and the data page's (tests/test_frames.py) has commands run."""
    unmarked, elsewhere = [], []
    for page in _pages():
        for marker, language, code in _code_blocks(page):
            if marker in (RUN_MARKER, PYTHON_MARKER):
                assert (marker == RUN_MARKER) == (language == "bash"), (page, marker, code)
                continue
            m = OTHER_MARKER.match(marker)
            if m is None:
                unmarked.append(f"{page}: {code.splitlines()[0]}")
            elif m.group(2):
                elsewhere.append((page, m.group(2)))
    assert not unmarked, "code blocks that no test runs and that do not say why:\n" + "\n".join(unmarked)
    for page, test_file in elsewhere:
        assert page.rsplit("/", 1)[-1] in (ROOT / test_file).read_text(encoding="utf-8"), (page, test_file)
    run = {page for page, _ in _marked_commands()}
    assert {f"howto/{p}" for p in ("solve.md", "simulate.md", "continue.md", "optimize.md", "check.md",
                                   "calibrate.md", "sweep.md", "index.md", "energy.md")} <= run, run


def _committed_results(folder):
    """``folder/results/NAME`` a link to each committed result set, for pages that read them (a page's
    command writing a new ``results/NAME`` writes into ``folder``)."""
    (folder / "results").mkdir()
    for entry in (ROOT / "results").iterdir():
        (folder / "results" / entry.name).symlink_to(entry, target_is_directory=entry.is_dir())


def _run_line(line, capsys):
    """One command line as a shell would run it: ``hipslip ARGS`` through the CLI's main (a ``> FILE``
    redirect and a ``*`` glob), ``python examples/SCRIPT.py ARGS`` (the repository's script, in this
    folder), ``mkdir -p DIR``; its exit code and what it printed on stdout."""
    import glob
    import runpy
    import shlex

    from hipslip_casadi.cli import main

    words = shlex.split(line)
    out = None
    if ">" in words:
        words, out = words[:words.index(">")], words[words.index(">") + 1]
    if words[:2] == ["mkdir", "-p"]:
        Path(words[2]).mkdir(parents=True, exist_ok=True)
        return 0, ""
    argv = [w for word in words[1:] for w in (sorted(glob.glob(word)) if "*" in word else [word])]
    capsys.readouterr()
    if words[0] == "python" and words[1].startswith("examples/"):
        script = str(ROOT / words[1])
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(sys, "argv", [script, *argv[1:]])
            try:
                runpy.run_path(script, run_name="__main__")
                code = 0
            except SystemExit as stop:
                code = stop.code or 0
    else:
        assert words[0] == "hipslip", line
        code = main(argv)
    printed = capsys.readouterr().out
    if out is not None:
        Path(out).write_text(printed)
        assert Path(out).stat().st_size > 0
    return code, printed


@pytest.mark.parametrize("page", [p for p in _pages() if any(m in (RUN_MARKER, PYTHON_MARKER)
                                                              for m, _, _ in _code_blocks(p))])
def test_page_commands_and_python_run_as_written(page, tmp_path, monkeypatch, capsys):
    """Every line of a page's marked blocks, in one empty folder (beside links to the committed results/),
    in order; each exits 0, or the code its comment states (``# exit 1: ...``). Then the page's marked
    Python blocks, in order, in one namespace, and the ``test_*`` functions they define. With ``--json`` a
    command prints one JSON object, a failure too, holding the ``"key": "value"`` pairs its comment shows."""
    monkeypatch.chdir(tmp_path)
    _committed_results(tmp_path)
    for _, line in (c for c in _marked_commands() if c[0] == page):
        command, _, comment = line.partition("#")
        expected = int(m.group(1)) if (m := re.match(r"\s*exit (\d+)", comment)) else 0
        code, printed = _run_line(command, capsys)
        assert code == expected, f"{page}: {line}"
        if "--json" in command and ">" not in command:
            shown = json.loads(printed)
            for key, value in re.findall(r'"(\w+)": "([^"]*)"', comment):
                assert shown[key] == value, f"{page}: {line}: {key} is {shown[key]!r}"
    python = [code for marker, _, code in _code_blocks(page) if marker == PYTHON_MARKER]
    namespace = {"__name__": "page"}
    exec(compile("".join(python), str(DOCS / page), "exec"), namespace)
    for name, fn in list(namespace.items()):
        if name.startswith("test_") and callable(fn):
            fn()


def test_sweep_example_config_runs(tmp_path, capsys):
    """examples/sweep_example.toml through the CLI, its grid shrunk to 3 x 3 (everything else as written)."""
    from hipslip_casadi import schema
    from hipslip_casadi.cli import main

    text = (ROOT / "examples" / "sweep_example.toml").read_text()
    small = re.sub(r'relative_stiffness = "10:30:21"', 'relative_stiffness = "15:25:3"', text)
    small = re.sub(r'gravity = "0.2g0:1.5g0:27"', 'gravity = "0.8g0:1.2g0:3"', small)
    assert small.count(":3\"") == 2
    cfg = tmp_path / "small.toml"
    cfg.write_text(small)
    assert main(["sweep", "--config", str(cfg), "--out", "ex", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert schema.problems("sweep", d) == [] and d["verified_gaits"] == 9
    assert d["reference_point"]["values"] == {"relative_stiffness": 20.0, "gravity": 9.81}
    assert {"percent_positive_work.png", "max_multiplier.png", "sweep.csv"} <= set(os.listdir("ex"))


# ------------------------------------------------------------------ docstrings (python-control style)

#: Modules whose docstrings are being rewritten by other work in parallel; documented after it lands.
#: An entry covers the module and, for a package, every module under it. Empty: every module is covered.
NOT_YET_DOCUMENTED: set = set()
ALL_MODULES = [m.name for m in pkgutil.walk_packages(importlib.import_module("hipslip_casadi").__path__,
                                                     "hipslip_casadi.")]
#: Every module of the package whose public functions and methods document each of their arguments.
DOCUMENTED_MODULES = [m for m in ALL_MODULES
                      if not any(m == n or m.startswith(n + ".") for n in NOT_YET_DOCUMENTED)]


def test_not_yet_documented_names_existing_modules():
    assert NOT_YET_DOCUMENTED <= set(ALL_MODULES), NOT_YET_DOCUMENTED - set(ALL_MODULES)


def _public(mod):
    names = getattr(mod, "__all__", None) or [n for n in vars(mod) if not n.startswith("_")]
    for n in names:
        obj = getattr(mod, n, None)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and getattr(obj, "__module__", "") == mod.__name__:
            yield n, obj


def _undocumented(fn, doc):
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return []
    return [p.name for p in sig.parameters.values()
            if p.name not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
            and not re.search(rf"\b{re.escape(p.name)}\b", doc or "")]


@pytest.mark.parametrize("module", DOCUMENTED_MODULES)
def test_every_public_argument_is_documented(module):
    mod = importlib.import_module(module)
    missing = []
    for name, obj in _public(mod):
        if inspect.isfunction(obj):
            missing += [f"{name}({p})" for p in _undocumented(obj, obj.__doc__)]
            continue
        assert obj.__doc__, f"{module}.{name} has no docstring"
        if hasattr(obj, "__dataclass_fields__") or "__init__" in vars(obj):
            init_doc = (obj.__doc__ or "") + ((vars(obj).get("__init__").__doc__ or "") if "__init__" in vars(obj)
                                              else "")
            missing += [f"{name}({p})" for p in _undocumented(obj, init_doc)]
        for attr, fn in vars(obj).items():
            if not attr.startswith("_") and inspect.isfunction(fn):
                missing += [f"{name}.{attr}({p})" for p in _undocumented(fn, fn.__doc__)]
    assert not missing, f"{module}: arguments not named in the docstring: {', '.join(missing)}"


def test_every_module_has_an_entry_in_the_api_reference():
    """A module missing from docs/api.md has no target: references to it fail the -n build only where a
    docstring names it, so a new module would go undocumented silently. The commands (the CLI's internals,
    documented by the how-to pages) and ``__main__`` are left out."""
    api = set(re.findall(r"automodule:: (\S+)", (DOCS / "api.md").read_text(encoding="utf-8")))
    missing = [m for m in ALL_MODULES if m not in api and not m.endswith("__main__")
               and not (m == "hipslip_casadi.commands" or m.startswith("hipslip_casadi.commands."))]
    assert not missing, missing


# ------------------------------------------------------------------ exit codes


def test_exit_code_table_is_the_clis_and_each_code_is_tested():
    from hipslip_casadi.cli import EXIT_CODES

    assert sorted(EXIT_CODES) == [0, 1, 2, 130, 141, 143]
    doc = importlib.import_module("hipslip_casadi.cli").__doc__
    for code in EXIT_CODES:
        assert re.search(rf"^{code}\s", doc, re.M), code
    # the other test files (this one names every piece of evidence itself, so it must not count)
    tests = "".join(p.read_text() for p in (ROOT / "tests").glob("test_*.py") if p.name != "test_docs.py")
    # each code is asserted on a command's exit status by some test (the faults tests run the signals for real)
    for code, evidence in {0: r"main\(.*\) == 0\b", 1: r"main\(.*\) == 1\b", 2: r"main\(.*\) == 2\b",
                           130: r"returncode == 128 \+ signum", 143: r"returncode == 128 \+ signum",
                           141: r"returncode == EXIT_BROKEN_PIPE"}.items():
        assert re.search(evidence, tests), code
    assert re.search(r"parametrize\(\"signum\", \[signal.SIGINT, signal.SIGTERM\]", tests)
