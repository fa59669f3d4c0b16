"""Pages generated from the package, so that the documentation cannot drift from the code.

In a Markdown source, a line ``<!-- hipslip:schema -->`` becomes the output schema
reference (:func:`hipslip_casadi.schema.markdown`) and ``<!-- hipslip:exit-codes -->``
the exit-code table (:data:`hipslip_casadi.cli.EXIT_CODES`).
"""

from __future__ import annotations

import functools


def exit_code_table() -> str:
    """The exit codes of every command as a Markdown table."""
    from hipslip_casadi.cli import EXIT_CODES

    lines = ["| code | meaning | on stderr |", "| --- | --- | --- |"]
    for code, (meaning, stderr) in EXIT_CODES.items():
        lines.append(f"| {code} | {meaning} | {stderr} |")
    return "\n".join(lines) + "\n"


def _fill(app, docname, source):
    from hipslip_casadi import schema

    text = source[0]
    if "<!-- hipslip:schema -->" in text:
        text = text.replace("<!-- hipslip:schema -->", schema.markdown())
    if "<!-- hipslip:exit-codes -->" in text:
        text = text.replace("<!-- hipslip:exit-codes -->", exit_code_table())
    source[0] = text


def _plain_bars(app, what, name, obj, options, lines):
    """Docstrings write |x| for a modulus (the maths, not reST substitutions): escape the bars."""
    for i, line in enumerate(lines):
        if "|" in line:
            lines[i] = line.replace("\\|", "|").replace("|", "\\|")


def _no_inline_attribute_type(app, what, name, obj, options, lines):
    """Napoleon reads the first line of an attribute's docstring as ``type: text`` (a Google-style
    convention): "The exit codes: 0 ..." became the type "The exit codes" and lost its words. The
    package writes numpydoc, where that line is prose: an empty comment in front keeps it prose."""
    if what in ("attribute", "data", "property") and lines and ":" in lines[0]:
        lines[:0] = ["..", ""]


def _candidates(target, module, cls=None):
    """Full names a docstring's short or re-exported name may mean, nearest first: ``dense`` in
    ``hipslip_casadi.backends.compiled`` is ``hipslip_casadi.backends.compiled.dense``;
    ``hipslip_casadi.solve_gait`` (a re-export) is where the function is defined."""
    target = target.lstrip(".~").removesuffix("()")
    parts = (module or "").split(".")
    names = [f"{module}.{cls}.{target}"] if module and cls else []
    names += [".".join(parts[:i] + [target]) for i in range(len(parts), 0, -1)] + [target]
    for name in list(names):  # the defining module and name of each prefix that is a re-export
        parts = name.split(".")
        for i in range(2, len(parts) + 1):
            obj = _import(".".join(parts[:i]))
            home = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
            if all(isinstance(h, str) for h in home) and "<" not in home[1]:
                names.append(".".join([*home, *parts[i:]]))
    return names


def _in_submodules(target, module, domain):
    """``AXES`` in the docstring of the package ``hipslip_casadi.sweep`` (or of a module in it) is the
    one documented ``hipslip_casadi.sweep.<submodule>.AXES``, when exactly one submodule has it."""
    parts = (module or "").split(".")
    ending = _by_last_name(domain).get(target.rpartition(".")[2], ())
    for i in range(len(parts), 1, -1):
        found = {name for name in ending
                 if name.startswith(".".join(parts[:i]) + ".") and name.endswith("." + target)
                 and name.count(".") == i + target.count(".") + 1}
        if len(found) == 1:
            return found.pop()
    return None


def _resolve_package_name(app, env, node, contnode):
    """A reference of the package's docstrings to one of its own objects by a short, relative or
    re-exported name resolves to that object's entry in the API reference (and only to one that is
    documented there: a name without an entry stays a warning, which -n -W makes an error)."""
    if node.get("refdomain") != "py":
        return None
    domain = env.get_domain("py")
    names = _candidates(node["reftarget"], node.get("py:module"), node.get("py:class"))
    objtype = "mod" if node["reftype"] == "mod" else "obj"
    # the nearest names first; the two searches over every documented object only where they fail
    fallbacks = (lambda: _in_submodules(node["reftarget"].lstrip(".~"), node.get("py:module"), domain),
                 lambda: _reexported_value(node["reftarget"], domain))
    for name in names:
        found = _exact(app, env, domain, node, contnode, objtype, name)
        if found is not None:
            return found
    for fallback in fallbacks:
        name = fallback()
        names.append(name)
        found = _exact(app, env, domain, node, contnode, objtype, name) if name else None
        if found is not None:
            return found
    if node["reftype"] == "attr":  # a field of a documented dataclass: its entry describes the field
        for name in filter(None, names):
            owner, _, field = name.rpartition(".")
            cls = _import(owner)
            if field in getattr(cls, "__dataclass_fields__", ()):
                found = _exact(app, env, domain, node, contnode, "class", owner)
                if found is not None:
                    return found
    return None


_INDEX: dict = {}


def _by_last_name(domain):
    """The documented objects' full names by their last component (built once the objects are all read)."""
    key = (id(domain), len(domain.objects))
    if key not in _INDEX:
        _INDEX.clear()
        index: dict = {}
        for name in domain.objects:
            index.setdefault(name.rpartition(".")[2], []).append(name)
        _INDEX[key] = index
    return _INDEX[key]


def _reexported_value(target, domain):
    """``hipslip_casadi.gait.STRIDE_OUTPUTS``, a constant a package re-exports (a value has no
    ``__module__`` to say where it is defined), is the one documented ``hipslip_casadi.gait.<sub>.NAME``
    holding the very same object."""
    package, _, attr = target.lstrip(".~").rpartition(".")
    value = _import(target.lstrip(".~")) if package else None
    if value is None or hasattr(value, "__module__"):
        return None
    found = {name for name in _by_last_name(domain).get(attr, ())
             if name.startswith(package + ".") and name != target.lstrip(".~")
             and _import(name) is value}
    return found.pop() if len(found) == 1 else None


def _exact(app, env, domain, node, contnode, objtype, name):
    """The reference to the documented object ``name`` itself (not the fuzzy search's nearest ``*.name``)."""
    if name not in domain.objects:  # (the resolver's fuzzy search over every object is the slow path)
        return None
    found = domain.resolve_xref(env, node["refdoc"], app.builder, objtype, name, node, contnode)
    anchor = found.get("refid") or found.get("refuri", "").rpartition("#")[2] if found is not None else ""
    return found if anchor == name else None


@functools.lru_cache(maxsize=None)
def _import(name):
    """The object of a dotted name of the package, or None (remembered: a failed import is slow)."""
    import importlib

    head, *tail = name.split(".")
    if head != "hipslip_casadi":
        return None
    obj = importlib.import_module(head)
    for i, attr in enumerate(tail):
        if hasattr(obj, attr):
            obj = getattr(obj, attr)
            continue
        try:
            obj = importlib.import_module(".".join([head, *tail[:i + 1]]))
        except ImportError:
            return None
    return obj


def setup(app):
    app.connect("missing-reference", _resolve_package_name)
    app.connect("autodoc-process-docstring", _no_inline_attribute_type, priority=400)  # before napoleon (500)
    app.connect("source-read", _fill)
    app.connect("autodoc-process-docstring", _plain_bars)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
