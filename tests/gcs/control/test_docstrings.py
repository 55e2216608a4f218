"""Every public function and method of gcs.control has a numpydoc docstring that cites its equation.

The rule, for each public callable of every module of ``gcs.control``: a
module-level function, or a function, static method, class method or property
getter defined in a module-level class, whose name (and whose class's name)
does not start with ``_``, and which is defined in that module (not imported):

1. It has a docstring.
2. **Parameters.**  If it takes any parameter other than ``self`` or ``cls``,
   the docstring has a numpydoc ``Parameters`` section (the heading, then a
   line of dashes), and every parameter's name starts an entry there
   (``name : type``, or several names ``a, b : type``; ``*args`` as ``*args``).
3. **Returns.**  If its own body (not a nested function) has a ``return``
   with a value other than ``None``, the docstring has a ``Returns`` section;
   if it yields, a ``Yields`` section.
4. **Equation reference.**  The docstring cites at least one of:

   - an equation of the paper (Wang et al. 2026, equations (1) to (49)):
     ``(N)``, ``(N)-(M)`` or ``eq. (N)``, with 1 <= N <= 49, the ``(`` not
     directly after a letter, digit, ``/`` or ``.`` (``f(3)`` is a call,
     not a citation; ``eq.(3)`` is one).  The paper's
     corrections (docs/scheme.md, "The corrections at a glance") are cited by
     the number of the equation they correct, as in "corrected (19)-(20)";
   - for maths that the paper does not write, a labelled equation of a page of
     the docs: ``docs/PAGE.md (LABEL)``, where docs/PAGE.md exists and LABEL
     (capital letters and digits, at least one letter, e.g. ``R3``) ends a line
     of an indented equation block on that page, written ``(LABEL)``.

   A label may also stand alone, ``(LABEL)``, after a page has been named in
   the same docstring ("docs/ido.md (I2), with kappa of (I4)"): it is then a
   label of the page named last before it.

   Every such citation must resolve, wherever it appears in a docstring: a
   paper number outside 1..49 written as ``eq. (N)``, a page that does not
   exist, a label the page does not carry, or a lone label with no page named
   before it fails.  A bare ``(N)`` outside 1..49 is not taken for a citation
   (it may be prose); inside it is, so a docstring cannot write a shape as
   ``(3)``.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import re
import textwrap
from pathlib import Path

import pytest

import gcs.control

ROOT = Path(__file__).resolve().parents[3]
DOCS = ROOT / "docs"
PAPER_EQUATIONS = range(1, 50)  # the paper numbers its equations (1) to (49)

PAPER_REF = re.compile(r"(?<![\w/.])\((\d{1,2})\)")
EQ_REF = re.compile(r"\beq\.\s*\((\d+)\)")
LABEL = r"[A-Z][A-Z0-9]*\d[A-Z0-9]*"
# a page named (docs/PAGE.md), optionally followed by a label, or a bare label: it is on the last page named
DOCS_OR_LABEL = re.compile(rf"docs/(?P<page>[\w-]+\.md)(?:,?\s+\((?P<label>{LABEL})\))?|\((?P<bare>{LABEL})\)")
LABEL_LINE = re.compile(rf"^ {{4,}}.*\(({LABEL})\)\s*$")


def public_callables():
    """(qualified name, function) of every public callable of gcs.control, as the module docstring defines."""
    found = []
    for info in pkgutil.iter_modules(gcs.control.__path__):
        module = importlib.import_module(f"gcs.control.{info.name}")
        for name, obj in vars(module).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
                continue
            if inspect.isfunction(obj):
                found.append((f"{info.name}.{name}", obj))
            elif inspect.isclass(obj):
                for member, raw in vars(obj).items():
                    if member.startswith("_"):
                        continue
                    func = raw.fget if isinstance(raw, property) else getattr(raw, "__func__", raw)
                    if inspect.isfunction(func):
                        found.append((f"{info.name}.{name}.{member}", func))
    return sorted(found, key=lambda item: item[0])


def labels_of(page: str, docs: Path = DOCS) -> list[str]:
    """The equation labels of docs/PAGE.md: ``(LABEL)`` at the end of an indented line."""
    path = docs / page
    if not path.exists():
        return []
    return [m.group(1) for line in path.read_text(encoding="utf-8").splitlines() if (m := LABEL_LINE.match(line))]


def sections(doc: str) -> dict[str, list[str]]:
    """numpydoc sections of a docstring: heading -> its lines."""
    lines = doc.splitlines()
    out, current = {}, None
    for k, line in enumerate(lines):
        if k + 1 < len(lines) and line.strip() and re.fullmatch(r"-{3,}", lines[k + 1].strip()) \
                and len(lines[k + 1].strip()) >= len(line.strip()):
            current = line.strip()
            out[current] = []
        elif current is not None and not re.fullmatch(r"-{3,}", line.strip()):
            out[current].append(line)
    return out


def documented_names(lines: list[str]) -> set[str]:
    """The names that start entries of a Parameters section (``a, b : type`` gives a and b)."""
    names = set()
    for line in lines:
        if line and not line.startswith(" "):
            head = line.split(" : ", 1)[0].strip()
            names.update(part.strip() for part in head.split(","))
    return names


def body_returns(func) -> tuple[bool, bool]:
    """(returns a value, yields) of the function's own body."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(func)))
    root = tree.body[0]
    returns = yields = False
    stack = list(ast.iter_child_nodes(root))
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            continue
        if isinstance(node, ast.Return) and node.value is not None \
                and not (isinstance(node.value, ast.Constant) and node.value.value is None):
            returns = True
        if isinstance(node, (ast.Yield, ast.YieldFrom)):
            yields = True
        stack.extend(ast.iter_child_nodes(node))
    return returns, yields


def problems(func) -> list[str]:
    """What the rule of the module docstring finds wrong with one function's docstring."""
    doc = inspect.getdoc(func)
    if not doc:
        return ["no docstring"]
    found = []
    parts = sections(doc)
    params = [("*" if p.kind is p.VAR_POSITIONAL else "**" if p.kind is p.VAR_KEYWORD else "") + name
              for name, p in inspect.signature(func).parameters.items() if name not in ("self", "cls")]
    if params:
        if "Parameters" not in parts:
            found.append("no Parameters section")
        else:
            missing = [p for p in params if p not in documented_names(parts["Parameters"])]
            if missing:
                found.append(f"Parameters does not list {missing}")
    returns, yields = body_returns(func)
    if returns and "Returns" not in parts:
        found.append("no Returns section")
    if yields and "Yields" not in parts:
        found.append("no Yields section")
    cited = False
    for number in PAPER_REF.findall(doc):
        cited |= int(number) in PAPER_EQUATIONS
    for number in EQ_REF.findall(doc):
        if int(number) not in PAPER_EQUATIONS:
            found.append(f"eq. ({number}) is not an equation of the paper")
        else:
            cited = True
    page = None
    for m in DOCS_OR_LABEL.finditer(doc):
        if m.group("page"):
            page = m.group("page")
        label = m.group("label") or m.group("bare")
        if not label:
            continue
        if page is None:
            found.append(f"({label}) names no docs page before it")
        elif label not in labels_of(page):
            found.append(f"docs/{page} has no equation ({label})")
        elif m.group("page"):
            cited = True
    if not cited:
        found.append("cites no equation: neither a paper equation (1)-(49) nor docs/PAGE.md (LABEL)")
    return found


CALLABLES = public_callables()


def test_the_walk_finds_the_public_api():
    names = {name for name, _ in CALLABLES}
    assert len(names) > 90
    assert {"model.saturate", "ido.IntervalObserver.update", "cbf.Rows.count", "steps.StepCache.groups"} <= names
    assert not any(part.startswith("_") for name in names for part in name.split("."))


@pytest.mark.parametrize("name,func", CALLABLES, ids=[name for name, _ in CALLABLES])
def test_docstring(name, func):
    assert problems(func) == [], f"gcs/control/{name.split('.')[0]}.py::{name}: {problems(func)}"


def test_every_docs_label_is_unique_on_its_page():
    for path in sorted(DOCS.glob("*.md")):
        labels = labels_of(path.name)
        assert len(labels) == len(set(labels)), f"{path.name}: {sorted(set(x for x in labels if labels.count(x) > 1))}"


# The rule itself, on docstrings written to break it one way each.

def _good(x):
    """Good.

    ``X+ = max(X, 0)``, the positive part of corrected (19)-(20).

    Parameters
    ----------
    x : ndarray

    Returns
    -------
    ndarray
    """
    return x


def _no_equation(x):
    """No equation.

    Parameters
    ----------
    x : ndarray

    Returns
    -------
    ndarray
    """
    return x


def _unknown_label(x):
    """A label the page does not have: docs/ido.md (Z99).

    Parameters
    ----------
    x : ndarray

    Returns
    -------
    ndarray
    """
    return x


def _beyond_the_paper(x):
    """Eq. (50) does not exist: eq. (50).

    Parameters
    ----------
    x : ndarray

    Returns
    -------
    ndarray
    """
    return x


def _eq_without_space(x):
    """Cited as eq.(43).

    Parameters
    ----------
    x : ndarray

    Returns
    -------
    ndarray
    """
    return x


def _call_is_not_a_citation(x):
    """Computes f(3) and nothing from the paper.

    Parameters
    ----------
    x : ndarray

    Returns
    -------
    ndarray
    """
    return x


def _no_returns(x):
    """Returns a value without saying so, (28).

    Parameters
    ----------
    x : ndarray
    """
    return x


def _parameter_left_out(x, y):
    """Only one of two parameters, (28).

    Parameters
    ----------
    x : ndarray

    Returns
    -------
    ndarray
    """
    return x + y


def _no_parameters_section(x):
    """No Parameters section, (28).

    Returns
    -------
    ndarray
    """
    return x


def _nested_return_only(x):
    """Only a nested function returns, so no Returns is needed, (28).

    Parameters
    ----------
    x : ndarray
    """
    def inner():
        return x
    inner()


def _lone_label(x):
    """A label with no page before it: (I3), though it cites (28).

    Parameters
    ----------
    x : ndarray

    Returns
    -------
    ndarray
    """
    return x


def _second_label_on_the_page(x):
    """Two labels of one page, docs/ido.md (I2), with kappa of (I4) and (Z9).

    Parameters
    ----------
    x : ndarray

    Returns
    -------
    ndarray
    """
    return x


@pytest.mark.parametrize("func,expected", [
    (_good, []),
    (_nested_return_only, []),
    (_no_equation, ["cites no equation"]),
    (_eq_without_space, []),
    (_call_is_not_a_citation, ["cites no equation"]),
    (_unknown_label, ["docs/ido.md has no equation (Z99)", "cites no equation"]),
    (_beyond_the_paper, ["eq. (50) is not an equation of the paper", "cites no equation"]),
    (_no_returns, ["no Returns section"]),
    (_parameter_left_out, ["Parameters does not list ['y']"]),
    (_no_parameters_section, ["no Parameters section"]),
    (_lone_label, ["(I3) names no docs page before it"]),
    (_second_label_on_the_page, ["docs/ido.md has no equation (Z9)"]),
])
def test_the_rule(func, expected):
    found = problems(func)
    assert len(found) == len(expected), found
    for got, want in zip(found, expected):
        assert got.startswith(want), (got, want)


def test_a_docs_label_counts_only_at_the_end_of_an_equation_line(tmp_path):
    (tmp_path / "page.md").write_text("Prose that says (A1) is not a label.\n\n    x = y + 1        (A2)\n"
                                      "    y = (B3) + 2\n", encoding="utf-8")
    assert labels_of("page.md", tmp_path) == ["A2"]
