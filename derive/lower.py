"""Lower a ``FunctionSpec`` to straight-line code shared by every emitter.

Steps: every distinct sin/cos becomes one named temporary (computed once);
common subexpressions become numbered temporaries ``t0, t1, …`` (SymPy's
``cse``, canonical order, so the result is deterministic); exact zeros and
ones have already folded in the symbolic products. The C and CasADi printers
then print the same sequence of assignments, so both backends perform the
same operations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import symengine as se
import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.str import StrPrinter

from .functions import FunctionSpec


@dataclass(frozen=True)
class Lowered:
    """Straight-line form of one function, as SymPy expressions for the printers.

    ``loads``: (local, argument, index) input reads; ``assigns``: (local,
    expression) in evaluation order (trig, CSE temporaries, then the spec's
    explicit steps); ``stores``: (argument, index, expression). ``names`` maps
    symbol names to the locals printed for them.
    """

    spec: FunctionSpec
    loads: tuple[tuple[str, str, int], ...]
    assigns: tuple[tuple[str, sp.Expr], ...]
    stores: tuple[tuple[str, int, sp.Expr], ...]
    names: dict[str, str]
    ops: int


def count_ops(expr: se.Basic) -> int:
    """Arithmetic operations of one expression: +, -, ×, ÷, powers and calls."""
    if not expr.args:
        return 0
    own = len(expr.args) - 1 if isinstance(expr, (se.Add, se.Mul)) else 1
    return own + sum(count_ops(a) for a in expr.args)


def _free(exprs: list[se.Basic]) -> set[se.Basic]:
    out: set[se.Basic] = set()
    for e in exprs:
        out |= se.sympify(e).free_symbols
    return out


def lower(spec: FunctionSpec) -> Lowered:
    """Common subexpressions over the outputs (or the spec's prelude), then print order."""
    outputs = [se.sympify(e) for arg in spec.outputs for e in arg.values]
    prelude = [(sym, se.sympify(e)) for sym, e in spec.prelude]
    cse_in = [e for _, e in prelude] + ([] if spec.steps else outputs)
    replacements, reduced = se.cse(cse_in) if cse_in else ([], [])
    names: dict[str, str] = {}
    for k, (sym, _) in enumerate(replacements):
        names[sym.name] = f"t{k}"

    tail = [e for _, e in spec.steps] + (outputs if spec.steps else [])
    used = _free([e for _, e in replacements] + list(reduced) + tail)
    trig = [t for t in spec.trig if t.symbol in used]
    used |= {t.q for t in trig}

    loads = []
    for arg in spec.inputs:
        for k, sym in enumerate(arg.values):
            if sym in used:
                names[sym.name] = sym.name
                loads.append((sym.name, arg.name, k))

    assigns: list[tuple[str, se.Basic]] = []
    for t in trig:
        names[t.symbol.name] = t.symbol.name
        assigns.append((t.symbol.name, getattr(se, t.func)(t.q)))
    assigns += [(names[sym.name], e) for sym, e in replacements]
    reduced = list(reduced)
    for sym, _ in prelude:
        names[sym.name] = sym.name
        assigns.append((sym.name, reduced.pop(0)))
    for sym, e in spec.steps:
        names[sym.name] = sym.name
        assigns.append((sym.name, e))
    final = outputs if spec.steps else reduced

    stores = []
    k = 0
    for arg in spec.outputs:
        for i in range(arg.size):
            stores.append((arg.name, i, final[k]))
            k += 1
    ops = sum(count_ops(e) for _, e in assigns) + sum(count_ops(e) for _, _, e in stores)
    to_sympy = sp.sympify
    return Lowered(spec, tuple(loads), tuple((n, to_sympy(e)) for n, e in assigns),
                   tuple((a, i, to_sympy(e)) for a, i, e in stores), names, ops)


def float_literal(value: float) -> str:
    """Round-trip float text (shortest repr), always with a decimal point."""
    text = repr(float(value))
    if "inf" in text or "nan" in text:
        raise ValueError(f"non-finite constant {text} in generated code")
    if "." not in text and "e" not in text:
        text += ".0"
    return text


class CPrinter(C99CodePrinter):
    """C99 with locals' names, round-trip floats and multiplications for small powers."""

    def __init__(self, names: dict[str, str]) -> None:
        super().__init__({"strict": False})
        self._names = names

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return self._names[expr.name]

    def _print_Float(self, expr: sp.Float) -> str:
        return float_literal(float(expr))

    def _print_Rational(self, expr: sp.Rational) -> str:
        return f"{float_literal(expr.p)}/{float_literal(expr.q)}"

    def _print_Integer(self, expr: sp.Integer) -> str:
        return float_literal(int(expr))

    def _print_Pi(self, expr: sp.Expr) -> str:
        return float_literal(math.pi)

    def _print_Pow(self, expr: sp.Pow) -> str:
        base, exp = expr.args
        b = self.parenthesize(base, 100)
        if exp == 2:
            return f"({b}*{b})"
        if exp == 3:
            return f"({b}*{b}*{b})"
        if exp == -1:
            return f"(1.0/{b})"
        if exp == -2:
            return f"(1.0/({b}*{b}))"
        return super()._print_Pow(expr)


class CasadiPrinter(StrPrinter):
    """Python expressions over CasADi SX, mirroring ``CPrinter`` operation for operation."""

    def __init__(self, names: dict[str, str]) -> None:
        super().__init__()
        self._names = names

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return self._names[expr.name]

    def _print_Float(self, expr: sp.Float) -> str:
        return float_literal(float(expr))

    def _print_Rational(self, expr: sp.Rational) -> str:
        return f"({float_literal(expr.p)}/{float_literal(expr.q)})"

    def _print_Integer(self, expr: sp.Integer) -> str:
        return float_literal(int(expr))

    def _print_Pi(self, expr: sp.Expr) -> str:
        return float_literal(math.pi)

    def _print_Pow(self, expr: sp.Pow) -> str:
        base, exp = expr.args
        b = self.parenthesize(base, 100)
        if exp == 2:
            return f"({b}*{b})"
        if exp == 3:
            return f"({b}*{b}*{b})"
        if exp == -1:
            return f"(1.0/{b})"
        if exp == -2:
            return f"(1.0/({b}*{b}))"
        if exp == sp.Rational(1, 2):
            return f"ca.sqrt({b})"
        return f"({b})**({self._print(exp)})"

    def _print_Function(self, expr: sp.Expr) -> str:
        fn = {"sin": "sin", "cos": "cos", "tan": "tan", "atan2": "atan2", "Abs": "fabs"}
        name = expr.func.__name__
        if name not in fn:
            raise NotImplementedError(f"no CasADi mapping for {name}")
        return f"ca.{fn[name]}({', '.join(self._print(a) for a in expr.args)})"

    _print_Abs = _print_Function
