"""The expressions of a sweep's ``[set]`` table: arithmetic over the sweep variables, no ``eval``.

An :class:`Expr` is parsed with :mod:`ast` and checked when the sweep file is loaded (only
numbers, strings, the variables, ``base``, :data:`CONSTANTS` and :data:`FUNCTIONS`; the
operators ``+ - * / // % **``, comparisons, ``and or not`` and ``x if c else y``), then
evaluated node by node.  No intermediate result may be an integer above
:data:`MAX_INT_BITS` bits or a text above :data:`MAX_STR_LEN` characters; ``*`` and ``**``
check before they compute, so ``10 ** 10 ** 10`` fails at once instead of never finishing.
"""
from __future__ import annotations

import ast
import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from ..errors import SweepError
from ..schema import TableReader, close_matches

__all__ = ["Expr", "FUNCTIONS", "CONSTANTS", "MAX_INT_BITS", "MAX_STR_LEN"]

#: The functions an expression may call.
FUNCTIONS: dict[str, Callable[..., Any]] = {
    "abs": abs, "min": min, "max": max, "round": round, "int": int, "float": float,
    "sqrt": math.sqrt, "exp": math.exp, "log": math.log, "log10": math.log10,
    "ceil": math.ceil, "floor": math.floor}
#: The named constants of expressions.
CONSTANTS: dict[str, float] = {"pi": math.pi, "e": math.e}
#: Largest integer (in bits) and text (in characters) an expression may produce: a start
#: value needs neither more than a double's range nor long texts.
MAX_INT_BITS = 1024
MAX_STR_LEN = 10_000


def _bounded(value: Any) -> Any:
    """``value``, if its size is within the limits of an expression's result."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > MAX_INT_BITS:
        raise OverflowError(f"integer of {value.bit_length()} bits exceeds {MAX_INT_BITS} bits")
    if isinstance(value, str) and len(value) > MAX_STR_LEN:
        raise OverflowError(f"text of {len(value)} characters exceeds {MAX_STR_LEN}")
    return value


def _mul(a: Any, b: Any) -> Any:
    """``a * b``, refusing a repeated text longer than the limit before building it."""
    for text, n in ((a, b), (b, a)):
        if isinstance(text, str) and isinstance(n, int) and len(text) * n > MAX_STR_LEN:
            raise OverflowError(f"text of {len(text) * n} characters exceeds {MAX_STR_LEN}")
    return a * b


def _pow(a: Any, b: Any) -> Any:
    """``a ** b``, refusing an integer result above the limit before computing it."""
    if isinstance(a, int) and isinstance(b, int) and abs(a) > 1 and b > 0:
        bits = b * math.log2(abs(a))
        if bits > MAX_INT_BITS:
            raise OverflowError(f"{a} ** {b} has about {bits:.3g} bits, more than {MAX_INT_BITS}")
    return a ** b


_BINOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: _mul,
    ast.Div: lambda a, b: a / b, ast.FloorDiv: lambda a, b: a // b, ast.Mod: lambda a, b: a % b,
    ast.Pow: _pow}
_CMPOPS: dict[type, Callable[[Any, Any], bool]] = {
    ast.Eq: lambda a, b: a == b, ast.NotEq: lambda a, b: a != b, ast.Lt: lambda a, b: a < b,
    ast.LtE: lambda a, b: a <= b, ast.Gt: lambda a, b: a > b, ast.GtE: lambda a, b: a >= b}


class Expr:
    """A validated arithmetic expression of the sweep variables (no ``eval``)."""

    def __init__(self, text: str, names: Iterable[str], where: str, ctx: TableReader) -> None:
        self.text = text
        try:
            self.tree = ast.parse(text.strip(), mode="eval")
        except SyntaxError as exc:
            raise ctx.error(f"{where}: invalid expression {text!r}: {exc.msg}") from None
        allowed = set(names) | {"base"} | set(CONSTANTS)
        self.names: set[str] = set()
        for node in ast.walk(self.tree):
            if isinstance(node, ast.Call):
                if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS or node.keywords:
                    fname = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
                    raise ctx.error(f"{where}: unknown function '{fname}' in {text!r}"
                                    f"{close_matches(fname, FUNCTIONS)}; functions: {', '.join(FUNCTIONS)}")
            elif isinstance(node, ast.Name):
                if node.id in FUNCTIONS:
                    continue
                if node.id not in allowed:
                    raise ctx.error(f"{where}: unknown name '{node.id}' in {text!r}"
                                    f"{close_matches(node.id, allowed)}; variables: "
                                    f"{', '.join(sorted(names)) or '(none)'}")
                self.names.add(node.id)
            elif isinstance(node, ast.Constant):
                if not isinstance(node.value, (int, float, str, bool)):
                    raise ctx.error(f"{where}: constant {node.value!r} not allowed in {text!r}")
            elif not isinstance(node, (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Compare,
                                       ast.BoolOp, ast.IfExp, ast.Load, ast.operator,
                                       ast.unaryop, ast.cmpop, ast.boolop)):
                raise ctx.error(f"{where}: '{ast.unparse(node)}' is not allowed in an expression "
                                f"({text!r}); use arithmetic, comparisons and the listed functions")
            if isinstance(node, ast.BinOp) and type(node.op) not in _BINOPS:
                raise ctx.error(f"{where}: operator not allowed in {text!r}")
            if isinstance(node, ast.UnaryOp) and not isinstance(node.op, (ast.USub, ast.UAdd, ast.Not)):
                raise ctx.error(f"{where}: operator not allowed in {text!r}")

    def __call__(self, env: Mapping[str, Any]) -> Any:
        return self._eval(self.tree.body, env)

    def _eval(self, node: ast.AST, env: Mapping[str, Any]) -> Any:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name):
            if node.id in env:
                return env[node.id]
            return CONSTANTS[node.id]
        if isinstance(node, ast.BinOp):
            return _bounded(_BINOPS[type(node.op)](self._eval(node.left, env),
                                                   self._eval(node.right, env)))
        if isinstance(node, ast.UnaryOp):
            v = self._eval(node.operand, env)
            return -v if isinstance(node.op, ast.USub) else (+v if isinstance(node.op, ast.UAdd) else not v)
        if isinstance(node, ast.Compare):
            left = self._eval(node.left, env)
            for op, comp in zip(node.ops, node.comparators, strict=True):
                right = self._eval(comp, env)
                if not _CMPOPS[type(op)](left, right):
                    return False
                left = right
            return True
        if isinstance(node, ast.BoolOp):
            vals = (self._eval(v, env) for v in node.values)
            return all(vals) if isinstance(node.op, ast.And) else any(vals)
        if isinstance(node, ast.IfExp):
            return self._eval(node.body if self._eval(node.test, env) else node.orelse, env)
        if isinstance(node, ast.Call):
            assert isinstance(node.func, ast.Name)
            return _bounded(FUNCTIONS[node.func.id](*(self._eval(a, env) for a in node.args)))
        raise SweepError(f"cannot evaluate {ast.unparse(node)}")  # pragma: no cover - validated


