"""Safe arithmetic expressions for case files.

A case may give initial fields and prescribed motions as strings such as
``"1e-3*sin(2*pi*x/0.1)*cos(2*pi*y/0.1)"``. They are parsed with :mod:`ast` and checked against a
small whitelist before anything is compiled:

* numbers (int or float literals; booleans, strings and complex numbers are refused),
* the variables the key allows (a subset of ``x, y, z, t``) and the constant ``pi``,
* binary ``+ - * / **``, unary ``-`` and ``+``,
* calls of ``sin cos tan exp log sqrt abs tanh`` with exactly one positional argument.

Everything else (attributes, subscripts, comparisons, keywords, lambdas, other names, ...) is a
:class:`~rigidsph.io.errors.CaseError` naming the key and the offending token. The checked tree is
compiled once into a vectorised NumPy callable: every literal becomes a ``numpy.float64``, so
arithmetic never falls back to Python big integers (``9**9**9`` gives ``inf``, not a hang) and
``1/0`` gives ``inf`` rather than an exception.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from typing import Any

import numpy as np

from rigidsph.io.errors import CaseError

VARIABLES = ("x", "y", "z", "t")
FUNCTIONS = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "exp": np.exp,
    "log": np.log,
    "sqrt": np.sqrt,
    "abs": np.abs,
    "tanh": np.tanh,
}
CONSTANTS = {"pi": float(np.pi)}
MAX_LENGTH = 2000
MAX_NODES = 500

_BINOPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)
_UNARYOPS = (ast.USub, ast.UAdd)
_OP_SYMBOL = {
    ast.FloorDiv: "//",
    ast.Mod: "%",
    ast.MatMult: "@",
    ast.BitAnd: "&",
    ast.BitOr: "|",
    ast.BitXor: "^",
    ast.LShift: "<<",
    ast.RShift: ">>",
    ast.Invert: "~",
    ast.Not: "not",
}


class Expression:
    """A checked expression, callable as ``f(x=..., y=..., t=...)``.

    Variables that the expression uses must be passed (missing ones are taken as 0); the result is
    a float64 array broadcast to the common shape of the arguments, so a constant expression
    evaluated on an array of positions gives an array of the same shape.
    """

    def __init__(self, source: str, code: Any, names: frozenset[str], allowed: tuple[str, ...]):
        self.source = source
        self._code = code
        self.names = names  # variables the expression actually uses
        self.allowed = allowed

    @property
    def is_constant(self) -> bool:
        return not self.names

    def __call__(self, **variables: Any) -> np.ndarray:
        unknown = set(variables) - set(self.allowed)
        if unknown:
            raise TypeError(
                f"unexpected variable(s) {sorted(unknown)} for expression {self.source!r}"
            )
        arrays = {k: np.asarray(v, dtype=np.float64) for k, v in variables.items()}
        shape = np.broadcast_shapes(*(a.shape for a in arrays.values())) if arrays else ()
        namespace: dict[str, Any] = {"__builtins__": {}, "_c": np.float64}
        namespace.update(FUNCTIONS)
        namespace.update(CONSTANTS)
        for name in self.allowed:
            namespace[name] = arrays.get(name, np.float64(0.0))
        with np.errstate(all="ignore"):
            value = eval(self._code, namespace)  # noqa: S307 - tree checked against a whitelist
        return np.array(np.broadcast_to(np.asarray(value, dtype=np.float64), shape))

    def __repr__(self) -> str:
        return f"Expression({self.source!r})"


def _token(node: ast.AST, source: str) -> str:
    seg = ast.get_source_segment(source, node)
    if seg:
        return seg
    return type(node).__name__


def _check(node: ast.AST, source: str, key: str, allowed: tuple[str, ...], used: set[str]):
    """Validate ``node`` recursively, collecting the variable names used."""

    def bad(what: str, tok: ast.AST | None = None) -> CaseError:
        token = _token(tok if tok is not None else node, source)
        return CaseError(f"{what} {token!r} is not allowed in an expression", key, source)

    if isinstance(node, ast.Expression):
        _check(node.body, source, key, allowed, used)
    elif isinstance(node, ast.Constant):
        v = node.value
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise bad("literal")
    elif isinstance(node, ast.Name):
        if node.id in allowed:
            used.add(node.id)
        elif node.id not in CONSTANTS:
            if node.id in VARIABLES:
                raise CaseError(
                    f"variable {node.id!r} is not allowed here (allowed: {', '.join(allowed)})",
                    key,
                    source,
                )
            if node.id in FUNCTIONS:
                raise CaseError(
                    f"function {node.id!r} must be called, e.g. {node.id}(t)", key, source
                )
            names = ", ".join([*allowed, *CONSTANTS])
            raise CaseError(f"unknown name {node.id!r} (allowed names: {names})", key, source)
    elif isinstance(node, ast.BinOp):
        if not isinstance(node.op, _BINOPS):
            sym = _OP_SYMBOL.get(type(node.op), type(node.op).__name__)
            raise CaseError(f"operator {sym!r} is not allowed (use + - * / **)", key, source)
        _check(node.left, source, key, allowed, used)
        _check(node.right, source, key, allowed, used)
    elif isinstance(node, ast.UnaryOp):
        if not isinstance(node.op, _UNARYOPS):
            sym = _OP_SYMBOL.get(type(node.op), type(node.op).__name__)
            raise CaseError(f"operator {sym!r} is not allowed", key, source)
        _check(node.operand, source, key, allowed, used)
    elif isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            raise CaseError(
                f"function {_token(node.func, source)!r} is not allowed "
                f"(allowed: {', '.join(FUNCTIONS)})",
                key,
                source,
            )
        if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
            raise CaseError(
                f"{node.func.id}() takes exactly one argument: {_token(node, source)!r}",
                key,
                source,
            )
        _check(node.args[0], source, key, allowed, used)
    else:
        raise bad("syntax")


class _FloatLiterals(ast.NodeTransformer):
    """Wrap every numeric literal as ``_c(value)`` (numpy.float64) so arithmetic stays in NumPy."""

    def visit_Constant(self, node: ast.Constant) -> ast.AST:
        call = ast.Call(
            func=ast.Name(id="_c", ctx=ast.Load()),
            args=[ast.Constant(value=float(node.value))],
            keywords=[],
        )
        return ast.copy_location(call, node)


def compile_expression(
    source: Any, key: str = "expression", variables: Iterable[str] = VARIABLES
) -> Expression:
    """Check ``source`` and compile it to an :class:`Expression`.

    ``source`` may be a string or a plain number (int/float, converted to its ``repr``).
    ``variables`` lists the names the key allows (e.g. ``("t",)`` for a prescribed motion).
    Raises :class:`CaseError` naming ``key`` for anything outside the whitelist.
    """
    allowed = tuple(variables)
    if isinstance(source, bool) or not isinstance(source, str | int | float):
        raise CaseError(
            f'expected an expression string (e.g. "0" or "sin(t)"), got {type(source).__name__}',
            key,
            source,
        )
    text = source if isinstance(source, str) else repr(float(source))
    text = text.strip()
    if not text:
        raise CaseError("empty expression", key, source)
    if len(text) > MAX_LENGTH:
        raise CaseError(f"expression longer than {MAX_LENGTH} characters", key, source)
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        col = f" at column {exc.offset}" if exc.offset else ""
        raise CaseError(f"not a valid expression ({exc.msg}{col})", key, source) from None
    except (ValueError, RecursionError, MemoryError):
        raise CaseError("not a valid expression", key, source) from None
    if sum(1 for _ in ast.walk(tree)) > MAX_NODES:
        raise CaseError(f"expression too complex (more than {MAX_NODES} nodes)", key, source)
    used: set[str] = set()
    _check(tree, text, key, allowed, used)
    tree = ast.fix_missing_locations(_FloatLiterals().visit(tree))
    code = compile(tree, f"<{key}>", "eval")
    return Expression(text, code, frozenset(used), allowed)


def evaluate_checked(expr: Expression, key: str, **variables: Any) -> np.ndarray:
    """Evaluate ``expr`` and raise :class:`CaseError` if any value is not finite."""
    value = expr(**variables)
    if not np.all(np.isfinite(value)):
        raise CaseError(
            "evaluates to a non-finite value (inf or nan) on the domain", key, expr.source
        )
    return value
