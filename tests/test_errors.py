"""Every exception softfmu raises for a project condition is one of softfmu.errors' family, and
its message is a sentence: it starts with a capital (after a ``file:line: `` or ``where: ``
prefix) or with a code name (``t_end``, ``--set``, ``[target]``), and ends with a full stop (or
with a block after ``:\\n``, such as a compiler's output).  Checked on the source, so that
every raise site is covered, including those no other test reaches."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import softfmu.errors as errors

SOURCE = Path(errors.__file__).parent

#: builtins raised on purpose: an abstract method, Ctrl-C/SIGTERM handling (KeyboardInterrupt and
#: its subclasses Terminated, CampaignInterrupted), a module __getattr__ (Python's protocol)
CONTROL_FLOW = {
    "NotImplementedError",
    "KeyboardInterrupt",
    "Terminated",
    "CampaignInterrupted",
    "AttributeError",
}


def project_errors() -> set[str]:
    """Names of the classes under SoftFMUError: errors.py's and their subclasses elsewhere."""
    bases: dict[str, list[str]] = {}
    for p in SOURCE.rglob("*.py"):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef):
                bases[node.name] = [ast.unparse(b).split(".")[-1] for b in node.bases]
    known = {"SoftFMUError"}
    while True:
        more = {n for n, bs in bases.items() if n not in known and any(b in known for b in bs)}
        if not more:
            return known
        known |= more


def template(node: ast.expr) -> str | None:
    """The message with every placeholder as ``{}``; None if it is not a literal."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        return "".join(v.value if isinstance(v, ast.Constant) else "{}" for v in node.values)
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        left, right = template(node.left), template(node.right)
        return None if left is None and right is None else (left or "{}") + (right or "{}")
    return None


PREFIX = re.compile(r"^(\{\}(:\{\})?: )")
#: a sentence may open with a code name: t_end, pi_hat0, kind[j], controller.K_pi, h, --set, [target]
CODE_START = re.compile(r"^([a-z]\w*[_\[.(=0-9]|[a-z] |softfmu |--|\[|\{|['\"(])")


def is_sentence(text: str) -> bool:
    rest = PREFIX.sub("", text, count=1)
    if rest == "{}":  # "where: " before a sentence made elsewhere (unknown_name, one_of, _fail's)
        return True
    start = rest[:1].isupper() or rest[:1].isdigit() or bool(CODE_START.match(rest))
    end = text.rstrip().endswith((".", "?", "!")) or bool(re.search(r":\n\s*\{\}$", text))
    return start and end


def raise_sites() -> list[tuple[str, int, str, str | None]]:
    """(file, line, exception, message template) of every raise, ``return XError(…)`` and
    ``_fail(where, …)`` in softfmu/."""
    out = []
    for p in sorted(SOURCE.rglob("*.py")):
        rel = str(p.relative_to(SOURCE.parent))
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            call = None
            if isinstance(node, ast.Raise) and node.exc is not None:
                exc = node.exc
                if not isinstance(exc, ast.Call):
                    name = ast.unparse(exc)
                    if name[:1].isupper():
                        out.append((rel, node.lineno, name, None))
                    continue
                call = exc
            elif isinstance(node, ast.Return) and isinstance(node.value, ast.Call):
                if ast.unparse(node.value.func).endswith("Error"):
                    call = node.value
            if call is None:
                continue
            name = ast.unparse(call.func).split(".")[-1]
            if not name[:1].isupper() and name != "_fail":
                continue  # a helper returning the exception: its own return is checked
            arg = (
                call.args[1]
                if name == "_fail" and len(call.args) > 1
                else (call.args[0] if call.args else None)
            )
            out.append((rel, node.lineno, name, template(arg) if arg is not None else None))
    return out


def test_every_project_exception_is_of_the_family() -> None:
    family = project_errors()
    assert {"ParameterError", "SSPError", "GenerationError", "BuildError", "FMUError", "StoreError"} <= family
    sites = raise_sites()
    assert len(sites) > 250  # the scan sees the raise sites
    bare = [
        (f, ln, name)
        for f, ln, name, _ in sites
        if name not in family and name not in CONTROL_FLOW and name not in ("_fail", "FMUCallError")
    ]
    assert bare == []
    for cls in (errors.SSPError, errors.GenerationError, errors.ParameterError, errors.NotFoundError):
        assert issubclass(cls, errors.SoftFMUError) and issubclass(cls, (ValueError, KeyError))
    assert issubclass(errors.FMUError, RuntimeError) and issubclass(errors.BuildError, RuntimeError)


def test_every_message_is_a_sentence() -> None:
    bad = [
        (f, ln, name, text)
        for f, ln, name, text in raise_sites()
        if text is not None
        and name not in ("NotImplementedError", "AttributeError")
        and not is_sentence(text)
    ]
    assert bad == [], "\n".join(f"{f}:{ln}: {name}({t!r})" for f, ln, name, t in bad)


def test_the_sentence_rule_can_fail() -> None:
    assert is_sentence("Segment 2: m must be > 0 kg, got -1.")
    assert is_sentence("{}: Not an SSP archive.") and is_sentence("{}:{}: Invalid XML: {}.")
    assert is_sentence("t_end must be a positive multiple of dt, got {}.")
    assert is_sentence("Compiling {} failed:\n{}")
    assert not is_sentence("segment 2: m must be > 0 kg, got -1")  # no full stop
    assert not is_sentence("unknown scenario {}; available: {}.")  # no capital
    assert not is_sentence("{}: no such file.")


def test_unknown_name_messages() -> None:
    assert errors.unknown_name("variant", "hgh", ["push", "high"], "Scenario 'planar'") == (
        "Scenario 'planar' has no variant 'hgh'. Did you mean 'high'? Variants: high, push."
    )
    assert errors.unknown_name("scenario", "zzz", ["planar"]) == "Unknown scenario 'zzz'. Scenarios: planar."
    assert errors.did_you_mean("t_end", ["stop", "step"], {"t_end": "stop"}) == " Did you mean 'stop'?"
    assert errors.did_you_mean("lambda", ["Lambda", "Kd"]) == " Did you mean 'Lambda'?"
    assert (
        errors.one_of("x.kind", "pdd", ["pd", "lqr"])
        == "x.kind must be one of pd, lqr, got 'pdd'. Did you mean 'pd'?"
    )
