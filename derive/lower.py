"""Lower a ``FunctionSpec`` to straight-line code shared by every emitter.

Steps: the sin/cos symbols that are used become one temporary each;
common subexpressions become numbered temporaries ``t0, t1, …`` (SymEngine's
``cse``, canonical order, so the result is deterministic); exact zeros and
ones have already folded in the symbolic products. The C and CasADi printers
then print the same sequence of assignments, so both backends perform the
same operations.
"""

from __future__ import annotations

from dataclasses import dataclass

import symengine as se

from .functions import FunctionSpec


@dataclass(frozen=True)
class Lowered:
    """Straight-line form of one function.

    ``loads``: (local, argument, index) input reads; ``assigns``: (local,
    expression) in evaluation order (trig, CSE temporaries, then the spec's
    explicit steps); ``stores``: (argument, index, expression). ``names`` maps
    symbol names to the locals printed for them. ``trig``, one entry per
    assign: ("sin" or "cos", the local it is of) when the assign is exactly the
    sine or cosine of a local, else None; ``nested_trig``: whether a sine or
    cosine appears anywhere else (inside an assign or a store). The emitter
    plans the vector kernel from these, never from printed code.
    """

    spec: FunctionSpec
    loads: tuple[tuple[str, str, int], ...]
    assigns: tuple[tuple[str, se.Basic], ...]
    stores: tuple[tuple[str, int, se.Basic], ...]
    names: dict[str, str]
    ops: int
    trig: tuple[tuple[str, str] | None, ...] = ()
    nested_trig: bool = False


def _whole_trig(expr: se.Basic) -> tuple[str, str] | None:
    """("sin" or "cos", symbol name) when ``expr`` is exactly sin or cos of one symbol."""
    if isinstance(expr, (se.sin, se.cos)) and isinstance(expr.args[0], se.Symbol):
        return ("sin" if isinstance(expr, se.sin) else "cos", expr.args[0].name)
    return None


def count_ops(expr: se.Basic) -> int:
    """Arithmetic operations of one expression: +, -, ×, ÷, powers and calls."""
    if not expr.args:
        return 0
    own = len(expr.args) - 1 if isinstance(expr, (se.Add, se.Mul)) else 1
    return own + sum(count_ops(a) for a in expr.args)


CseCache = dict[tuple[se.Basic, ...], tuple[list[tuple[se.Basic, se.Basic]], list[se.Basic]]]


def lower(spec: FunctionSpec, cse_cache: CseCache | None = None) -> Lowered:
    """Blocks in order (CSE'd or verbatim), then the outputs CSE'd; dead code removed.

    ``cse_cache`` (one dict per robot) memoises the CSE of identical expression lists, so a
    block shared by several functions (the Christoffel symbols) is reduced once.
    """
    assigns: list[tuple[se.Symbol, se.Basic]] = []
    counter = 0

    def run_cse(exprs: list[se.Basic]) -> list[se.Basic]:
        nonlocal counter
        if not exprs:
            return []
        key = tuple(exprs)
        if cse_cache is not None and key in cse_cache:
            replacements, reduced = cse_cache[key]
        else:
            replacements, reduced = se.cse(exprs)
            if cse_cache is not None:
                cse_cache[key] = (replacements, reduced)
        rename = {sym: se.Symbol(f"t{counter + k}") for k, (sym, _) in enumerate(replacements)}
        counter += len(replacements)
        # One xreplace over all of them: per expression, SymEngine converts the dict again (O(n²);
        # 5.8 s against 0.6 s for the 2,839 temporaries of a 9-joint chain's Christoffel symbols).
        renamed = list(se.DenseMatrix([e for _, e in replacements] + list(reduced)).xreplace(rename)) \
            if replacements else list(reduced)
        assigns.extend((rename[sym], e) for (sym, _), e in zip(replacements, renamed, strict=False))
        return renamed[len(replacements):]

    for block in spec.blocks:
        if block.cse:
            # The block's CSE temporaries are emitted before all of its assignments, so an expression may not
            # use a symbol the same block assigns (put such a chain in a cse=False block, or inline it).
            own = {sym for sym, _ in block.assigns}
            for sym, e in block.assigns:
                if inner := sorted(x.name for x in se.sympify(e).free_symbols & own):
                    raise ValueError(f"{spec.name}: a CSE'd block assigns {sym} from {', '.join(inner)}, which "
                                     f"the same block assigns")
            values = run_cse([se.sympify(e) for _, e in block.assigns])
            assigns.extend((sym, v) for (sym, _), v in zip(block.assigns, values, strict=True))
        else:
            assigns.extend((sym, se.sympify(e)) for sym, e in block.assigns)
    final = run_cse([se.sympify(e) for arg in spec.outputs for e in arg.values])

    # Dead-code elimination: keep what the outputs need, transitively.
    needed: set[se.Basic] = set()
    for e in final:
        needed |= e.free_symbols
    kept: list[tuple[se.Symbol, se.Basic]] = []
    for sym, expr in reversed(assigns):
        if sym in needed:
            kept.append((sym, expr))
            needed |= expr.free_symbols
    kept.reverse()
    if spec.schedule:
        kept = critical_path_order(kept)
    trig = [t for t in spec.trig if t.symbol in needed]
    needed |= {t.q for t in trig}

    names: dict[str, str] = {}
    loads = []
    for arg in spec.inputs:
        for k, sym in enumerate(arg.values):
            if sym in needed:
                loads.append((sym.name, arg.name, k))
    body = [(t.symbol, getattr(se, t.func)(t.q)) for t in trig] + kept
    for sym, _ in body:
        names[sym.name] = sym.name
    for name, _, _ in loads:
        names[name] = name

    stores = []
    k = 0
    for arg in spec.outputs:
        for i in range(arg.size):
            stores.append((arg.name, i, final[k]))
            k += 1
    ops = sum(count_ops(e) for _, e in body) + sum(count_ops(e) for _, _, e in stores)
    trig_of = tuple(_whole_trig(e) for _, e in body)
    nested = any(bool(e.atoms(se.sin, se.cos)) for (_, e), whole in zip(body, trig_of, strict=True) if whole is None) \
        or any(bool(e.atoms(se.sin, se.cos)) for _, _, e in stores)
    return Lowered(spec, tuple(loads), tuple((s.name, e) for s, e in body), tuple(stores), names, ops,
                   trig_of, nested)


# Latencies [cycles] for ordering only (Zen 1 / Skylake ballpark): an add, multiply or FMA ~4, a
# double division ~13. Only their ratio matters: the division chain is the one to start early.
_ADD_MUL_CYCLES, _DIV_CYCLES = 4, 13


def _latency(expr: se.Basic, ready: dict[se.Basic, int]) -> int:
    """Cycles until ``expr`` is known, its symbols known after ``ready`` (inputs: 0), as a balanced tree."""
    if isinstance(expr, se.Symbol):
        return ready.get(expr, 0)
    if not expr.args:
        return 0
    inner = [_latency(a, ready) for a in expr.args]
    if isinstance(expr, se.Pow) and expr.args[1] == -1:
        return max(inner) + _DIV_CYCLES
    levels = max(1, (len(expr.args) - 1).bit_length()) if isinstance(expr, (se.Add, se.Mul)) else 1
    return max(inner) + levels * _ADD_MUL_CYCLES


def critical_path_order(assigns: list[tuple[se.Symbol, se.Basic]]) -> list[tuple[se.Symbol, se.Basic]]:
    """The same assignments, most critical first: list scheduling by the longest latency path to an output.

    Straight-line C runs in about source order (the core looks ~200 instructions ahead), so a
    serial chain of divisions written after the arithmetic that feeds only its last steps (an
    LDLᵀ after the whole mass matrix) runs alone at the end. Ordering each ready assignment by
    the latency still ahead of it interleaves the chain with the independent work. Ties keep the
    given order, so the result is deterministic.
    """
    import heapq

    index = {sym: k for k, (sym, _) in enumerate(assigns)}
    deps = [{index[s] for s in expr.free_symbols if s in index} for _, expr in assigns]
    users: list[list[int]] = [[] for _ in assigns]
    for k, ds in enumerate(deps):
        for d in ds:
            users[d].append(k)
    # Own latency of each assignment once its inputs are there, then the longest path to the end.
    own = [_latency(expr, {}) for _, expr in assigns]
    tail = [0] * len(assigns)
    for k in reversed(range(len(assigns))):
        tail[k] = own[k] + max((tail[u] for u in users[k]), default=0)
    waiting = [len(ds) for ds in deps]
    ready = [(-tail[k], k) for k in range(len(assigns)) if not waiting[k]]
    heapq.heapify(ready)
    out = []
    while ready:
        _, k = heapq.heappop(ready)
        out.append(assigns[k])
        for u in users[k]:
            waiting[u] -= 1
            if not waiting[u]:
                heapq.heappush(ready, (-tail[u], u))
    return out


def float_literal(value: float) -> str:
    """Round-trip float text (shortest repr), always with a decimal point."""
    text = repr(float(value))
    if "inf" in text or "nan" in text:
        raise ValueError(f"non-finite constant {text} in generated code")
    if "." not in text and "e" not in text:
        text += ".0"
    return text


# Binding strength, for parentheses.
_ATOM, _POW, _MUL, _ADD = 4, 3, 2, 1


class Printer:
    """Prints SymEngine expressions as straight-line code; one subclass per backend (``CPrinter``,
    ``CasadiPrinter``) supplies the function calls, the rest (operator order, parentheses, signs) is
    shared, so both backends perform the same operations in the same order.

    Terms of a sum and factors of a product are printed in sorted order, so
    the text never depends on hash or memory order.
    """

    def __init__(self, names: dict[str, str]) -> None:
        self.names = names

    def _call(self, name: str, args: tuple[se.Basic, ...]) -> str:
        """A call of sin, cos, tan, atan2 or sqrt."""
        raise NotImplementedError

    def _sign(self, arg: str) -> str:
        raise NotImplementedError

    def _power(self, base: str, exp: str) -> str:
        raise NotImplementedError

    def __call__(self, expr: se.Basic) -> str:
        return self._print(expr)[0]

    def _number(self, expr: se.Basic) -> str | None:
        if isinstance(expr, se.Integer):
            return float_literal(int(expr))
        if isinstance(expr, se.Rational):
            p, q = expr.get_num_den()
            return f"({float_literal(int(p))}/{float_literal(int(q))})"
        if isinstance(expr, se.RealDouble):
            return float_literal(float(expr))
        return None

    def _print(self, expr: se.Basic) -> tuple[str, int]:
        num = self._number(expr)
        if num is not None:
            return num, (_ATOM if not num.startswith("-") else _ADD)
        if isinstance(expr, se.Symbol):
            return self.names[expr.name], _ATOM
        if isinstance(expr, se.Add):
            return self._add(expr), _ADD
        if isinstance(expr, se.Mul):
            return self._mul(expr)
        if isinstance(expr, se.Pow):
            return self._pow(expr)
        name = type(expr).__name__.lower()
        if name in ("sin", "cos", "tan", "atan2", "sqrt"):
            return self._call(name, expr.args), _ATOM
        if name == "sign":
            return self._sign(self(expr.args[0])), _ATOM
        raise NotImplementedError(f"no printer for {type(expr).__name__}: {expr}")

    def _wrap(self, expr: se.Basic, strength: int) -> str:
        text, own = self._print(expr)
        return text if own > strength else f"({text})"

    def _add(self, expr: se.Add) -> str:
        terms = []
        for arg in expr.args:
            negative, magnitude = _split_sign(arg)
            text = self._wrap(magnitude, _ADD)
            terms.append((negative, text))
        terms.sort(key=lambda nt: (nt[0], nt[1]))  # positive terms first, then by text
        out = ""
        for k, (negative, text) in enumerate(terms):
            if k == 0:
                out = f"-{text}" if negative else text
            else:
                out += f" - {text}" if negative else f" + {text}"
        return out

    def _mul(self, expr: se.Mul) -> tuple[str, int]:
        negative, magnitude = _split_sign(expr)
        if negative:
            return f"-{self._wrap(magnitude, _MUL)}", _ADD
        num, den = [], []
        for arg in expr.args:
            if isinstance(arg, se.Pow) and isinstance(arg.args[1], se.Integer) and int(arg.args[1]) < 0:
                base, exp = arg.args
                den.append(self._wrap(base if int(exp) == -1 else se.Pow(base, -exp), _MUL))
            elif isinstance(arg, se.Integer) and int(arg) == 1:
                continue
            else:
                num.append(self._wrap(arg, _MUL))
        coeff = [t for t in num if t[0].isdigit()]
        rest = sorted(t for t in num if not t[0].isdigit())
        text = "*".join(coeff + rest) or "1.0"
        for d in sorted(den):
            text += f"/{d}"
        return text, _MUL

    def _pow(self, expr: se.Pow) -> tuple[str, int]:
        base, exp = expr.args
        b = self._wrap(base, _POW)
        if isinstance(exp, se.Integer):
            k = int(exp)
            if k == 2:
                return f"{b}*{b}", _MUL
            if k == 3:
                return f"{b}*{b}*{b}", _MUL
            if k == -1:
                return f"1.0/{b}", _MUL
            if k < 0:
                return f"1.0/({self(se.Pow(base, -exp))})", _MUL
        if exp == se.Rational(1, 2):
            return self._call("sqrt", (base,)), _ATOM
        return self._power(self(base), self(exp)), _ATOM


class CPrinter(Printer):
    """C99: sin and cos through the inline kernels (templates/c/kernels.h.jinja), libm otherwise."""

    def _call(self, name: str, args: tuple[se.Basic, ...]) -> str:
        if name in ("sin", "cos"):
            return f"armgen_{name}({self(args[0])})"
        return f"{name}({', '.join(self(a) for a in args)})"

    def _sign(self, arg: str) -> str:
        return f"((double)(({arg}) > 0.0) - (double)(({arg}) < 0.0))"

    def _power(self, base: str, exp: str) -> str:
        return f"pow({base}, {exp})"


class CasadiPrinter(Printer):
    """Python over CasADi SX (``ca.`` functions)."""

    def _call(self, name: str, args: tuple[se.Basic, ...]) -> str:
        return f"ca.{name}({', '.join(self(a) for a in args)})"

    def _sign(self, arg: str) -> str:
        return f"ca.sign({arg})"

    def _power(self, base: str, exp: str) -> str:
        return f"ca.power({base}, {exp})"


def _split_sign(expr: se.Basic) -> tuple[bool, se.Basic]:
    """(True, -expr) when expr prints with a leading minus, else (False, expr)."""
    if isinstance(expr, (se.Integer, se.Rational, se.RealDouble)):
        return (float(expr) < 0, -expr if float(expr) < 0 else expr)
    if isinstance(expr, se.Mul):
        coeff = expr.args[0]
        for arg in expr.args:
            if isinstance(arg, (se.Integer, se.Rational, se.RealDouble)):
                coeff = arg
                break
        else:
            return False, expr
        if float(coeff) < 0:
            return True, -expr
    return False, expr
