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

import sympy as sp
from sympy.core.sorting import default_sort_key
from sympy.printing.c import C99CodePrinter
from sympy.printing.str import StrPrinter

from .functions import FunctionSpec


@dataclass(frozen=True)
class Lowered:
    """Straight-line form of one function.

    ``loads``: (local, argument, index) input reads; ``assigns``: (local,
    expression) in evaluation order (trig first, then CSE temporaries);
    ``stores``: (argument, index, expression).
    """

    spec: FunctionSpec
    loads: tuple[tuple[str, str, int], ...]
    assigns: tuple[tuple[str, sp.Expr], ...]
    stores: tuple[tuple[str, int, sp.Expr], ...]
    names: dict[sp.Symbol, str]

    @property
    def ops(self) -> int:
        """Arithmetic operation count (each sin/cos counts as one)."""
        exprs = [e for _, e in self.assigns] + [e for _, _, e in self.stores]
        return int(sum(sp.count_ops(e) for e in exprs))


def _trig_name(fn: str, arg: sp.Expr, index: dict[sp.Symbol, int], used: set[str]) -> str:
    prefix = "s" if fn == "sin" else "c"
    syms = sorted(arg.free_symbols, key=default_sort_key)
    if len(syms) == 1 and syms[0] in index:
        name = f"{prefix}{index[syms[0]]}"
        if name not in used:
            return name
    k = 0
    while f"{prefix}x{k}" in used:
        k += 1
    return f"{prefix}x{k}"


def lower(spec: FunctionSpec) -> Lowered:
    names: dict[sp.Symbol, str] = {}
    loads = []
    index: dict[sp.Symbol, int] = {}
    outputs = [e for arg in spec.outputs for e in arg.values]
    free = set().union(*(sp.sympify(e).free_symbols for e in outputs)) if outputs else set()
    for arg in spec.inputs:
        for k, sym in enumerate(arg.values):
            index[sym] = k + 1
            if sym in free:
                names[sym] = str(sym)
                loads.append((str(sym), arg.name, k))

    # One temporary per distinct sin/cos, in a canonical order.
    atoms = set()
    for e in outputs:
        atoms |= sp.sympify(e).atoms(sp.sin, sp.cos)
    trig_subs: dict[sp.Expr, sp.Symbol] = {}
    assigns: list[tuple[str, sp.Expr]] = []
    used: set[str] = set()
    for atom in sorted(atoms, key=default_sort_key):
        name = _trig_name(atom.func.__name__, atom.args[0], index, used)
        used.add(name)
        sym = sp.Symbol(name, real=True)
        trig_subs[atom] = sym
        names[sym] = name
        assigns.append((name, atom))
    reduced_in = [sp.sympify(e).xreplace(trig_subs) for e in outputs]

    temps = sp.numbered_symbols("t", real=True)
    replacements, reduced = sp.cse(reduced_in, symbols=temps, optimizations="basic", order="canonical")
    for sym, expr in replacements:
        names[sym] = str(sym)
        assigns.append((str(sym), expr))

    stores = []
    k = 0
    for arg in spec.outputs:
        for i in range(arg.size):
            stores.append((arg.name, i, reduced[k]))
            k += 1
    return Lowered(spec, tuple(loads), tuple(assigns), tuple(stores), names)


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

    def __init__(self, names: dict[sp.Symbol, str]) -> None:
        super().__init__({"strict": False})
        self._names = names

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return self._names[expr]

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

    def __init__(self, names: dict[sp.Symbol, str]) -> None:
        super().__init__()
        self._names = names

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return self._names[expr]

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
