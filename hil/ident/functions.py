"""Modulating functions: typed expressions in ``t`` and built-in families (Wysocki, eq. 2).

A modulating function of degree n on [t0, tk] is f ∈ Cⁿ with f⁽ⁱ⁾(t0) = f⁽ⁱ⁾(tk) = 0 for i < n and
f ∉ Ker Sⁿ (eq. 2). Every function here is stored as a *shape* g(s) on s ∈ [0, 1] placed on a support
[a, b] ⊆ [t0, tk]:  f(t) = g((t − a)/(b − a)) inside the support, 0 outside, so
f⁽ⁱ⁾(t) = (b − a)⁻ⁱ g⁽ⁱ⁾(s). Derivatives are exact (sympy), then lambdified to numpy; one shape is
shared by all its translates, which keeps many compact-support functions cheap.

A function whose support is a sub-window [a, b] and that meets eq. (2) at a and b is also a modulating
function of the whole window (it vanishes, with its derivatives, everywhere outside [a, b]).

sympy is imported when a shape needs it (a typed function, the paper's families, a bump power or
order that hil.ident.bumps does not write out): the default bumps' derivatives are the code sympy
prints for them, written out there, so that `hil identify` does not wait for sympy.

Typed expressions are parsed without ``eval``: the text is parsed by Python's ``ast`` into a tree,
every node is checked against a whitelist (numbers, ``t``, ``pi``, ``E``, + − * / **, and the math
functions of ``ALLOWED_FUNCTIONS``) and the tree is translated node by node into sympy objects.
Attribute access, subscripts, strings, keywords, lambdas and unknown names are refused.

Built-in families:
- ``compact_support_family`` (default): bumps (4 s (1 − s))^p on overlapping sub-windows.
- ``loeb_cahen_family``: s^p (1 − s)^q on the whole window (Loeb & Cahen 1965).
- ``hartley_family``: Σ_j (−1)^j C(N, j) cas((N + m − j) ω0 (t − t0)), cas = cos + sin,
  ω0 = 2π/(tk − t0) (the Hartley modulating functions of Unbehauen & Rao 1987; the Fourier
  family of Pearson & Lee 1985 written with real functions).
"""
from __future__ import annotations

import ast
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hil.ident.bumps import DERIVATIVES as WRITTEN_BUMP_DERIVATIVES
from hil.ident.modulating import IdentificationError

if TYPE_CHECKING:
    import sympy

ALLOWED_FUNCTION_NAMES = ("sin", "cos", "tan", "exp", "log", "sqrt", "sinh", "cosh", "tanh", "atan",
                          "asin", "acos")
MAX_EXPRESSION_CHARS = 500
END_CONDITION_RTOL = 1e-9


class ModulatingFunctionError(IdentificationError):
    """An expression that is not a (safe, valid) modulating function of the required degree."""


def _import_sympy() -> None:
    """Bind sympy, the symbols S (s) and T (t), ALLOWED_FUNCTIONS and ALLOWED_CONSTANTS in this
    module, once: the code that uses them calls this first (see the module docstring)."""
    global sympy, S, T, ALLOWED_FUNCTIONS, ALLOWED_CONSTANTS
    if "ALLOWED_CONSTANTS" in globals():
        return
    import sympy

    S = sympy.Symbol("s", real=True)
    T = sympy.Symbol("t", real=True)
    ALLOWED_FUNCTIONS = {name: getattr(sympy, name) for name in ALLOWED_FUNCTION_NAMES}
    ALLOWED_CONSTANTS = {"pi": sympy.pi, "E": sympy.E, "e": sympy.E}


class _Translator:
    """AST → sympy, one whitelisted node type at a time (no eval, no attribute access)."""

    _BINARY = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
               ast.Mult: lambda a, b: a * b, ast.Div: lambda a, b: a / b,
               ast.Pow: lambda a, b: a ** b}

    def __init__(self, text: str) -> None:
        self.text = text

    def refuse(self, why: str) -> ModulatingFunctionError:
        return ModulatingFunctionError(f"modulating function {self.text!r}: {why}")

    def convert(self, node: ast.AST) -> sympy.Expr:
        if isinstance(node, ast.Expression):
            return self.convert(node.body)
        if isinstance(node, ast.Constant):
            return self._constant(node)
        if isinstance(node, ast.Name):
            return self._name(node)
        if isinstance(node, ast.BinOp):
            op = self._BINARY.get(type(node.op))
            if op is None:
                hint = " (use ** for powers)" if isinstance(node.op, ast.BitXor) else ""
                raise self.refuse(f"operator {type(node.op).__name__} is not allowed{hint}")
            return op(self.convert(node.left), self.convert(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            operand = self.convert(node.operand)
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.Call):
            return self._call(node)
        raise self.refuse(f"{type(node).__name__} is not allowed in a modulating function")

    def _constant(self, node: ast.Constant) -> sympy.Expr:
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise self.refuse(f"only numbers are allowed as constants, not {node.value!r}")
        # Rational from the literal keeps end conditions such as cos(0.1*pi*20) - 1 exact.
        return sympy.Rational(repr(node.value)) if isinstance(node.value, float) \
            else sympy.Integer(node.value)

    def _name(self, node: ast.Name) -> sympy.Expr:
        if node.id == "t":
            return T
        if node.id in ALLOWED_CONSTANTS:
            return ALLOWED_CONSTANTS[node.id]
        raise self.refuse(f"unknown name {node.id!r} (only t, pi, E and "
                          f"{', '.join(sorted(ALLOWED_FUNCTIONS))} are allowed)")

    def _call(self, node: ast.Call) -> sympy.Expr:
        if not isinstance(node.func, ast.Name) or node.func.id not in ALLOWED_FUNCTIONS:
            name = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
            raise self.refuse(f"function {name!r} is not allowed "
                              f"(allowed: {', '.join(sorted(ALLOWED_FUNCTIONS))})")
        if node.keywords or len(node.args) != 1:
            raise self.refuse(f"{node.func.id}() takes exactly one positional argument")
        return ALLOWED_FUNCTIONS[node.func.id](self.convert(node.args[0]))


def parse_expression(text: str) -> sympy.Expr:
    """Parse a math expression in ``t`` safely into a sympy expression (see module docstring)."""
    _import_sympy()
    if not isinstance(text, str) or not text.strip():
        raise ModulatingFunctionError("modulating function: empty expression")
    if len(text) > MAX_EXPRESSION_CHARS:
        raise ModulatingFunctionError(f"modulating function: longer than {MAX_EXPRESSION_CHARS} chars")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ModulatingFunctionError(f"modulating function {text!r}: syntax error: {exc.msg}") from None
    expr = _Translator(text).convert(tree)
    if not isinstance(expr, sympy.Expr) or not expr.free_symbols <= {T}:
        raise ModulatingFunctionError(f"modulating function {text!r}: not an expression in t")
    return expr


@dataclass(eq=False)
class Shape:
    """g(s) on s ∈ [0, 1], with exact derivatives lambdified on demand."""
    expr: sympy.Expr
    label: str
    _cache: dict[int, Callable[[np.ndarray], np.ndarray]] = field(default_factory=dict, repr=False)
    polynomial_degree: int | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        _import_sympy()
        # Known polynomial degree lets the quadrature use one exact Gauss panel per interval.
        if self.expr.is_polynomial(S):
            self.polynomial_degree = int(sympy.degree(self.expr, S)) if self.expr.has(S) else 0

    def derivative(self, order: int) -> Callable[[np.ndarray], np.ndarray]:
        """g⁽ᵒʳᵈᵉʳ⁾ as a numpy function of s (always returns an array the shape of s)."""
        if order not in self._cache:
            _import_sympy()
            d = sympy.diff(self.expr, S, order) if order else self.expr
            self._cache[order] = _on_array(sympy.lambdify(S, d, modules="numpy"))
        return self._cache[order]

    def check_end_conditions(self, degree: int) -> None:
        """Eq. (2) at s = 0 and s = 1 for i < degree, and g⁽ᵈᵉᵍʳᵉᵉ⁾ not identically zero."""
        probe = np.linspace(0.0, 1.0, 2001)
        for order in range(degree + 1):
            with np.errstate(all="ignore"):  # an overflow is refused just below, in one line
                values = self.derivative(order)(probe)
            if not np.all(np.isfinite(values)):
                raise ModulatingFunctionError(
                    f"modulating function {self.label!r}: derivative {order} is not finite on the window")
            scale = float(np.max(np.abs(values)))
            if order == 0 and scale == 0.0:
                raise ModulatingFunctionError(f"modulating function {self.label!r} vanishes identically")
            if order == degree:
                if scale == 0.0:
                    raise ModulatingFunctionError(
                        f"modulating function {self.label!r}: derivative {order} vanishes identically "
                        f"(f is a polynomial of degree < {degree}, excluded by eq. 2)")
                break
            for end, s_end in (("t0", 0.0), ("tk", 1.0)):
                value = float(self.derivative(order)(np.array([s_end]))[0])
                if abs(value) > END_CONDITION_RTOL * scale:
                    raise ModulatingFunctionError(
                        f"modulating function {self.label!r} fails eq. (2) for degree {degree}: "
                        f"derivative {order} at {end} is {value:.6g}, not 0")


def _on_array(fn: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
    """fn(s) as an array of floats the shape of s (a constant derivative returns a number)."""
    return lambda s: np.broadcast_to(np.asarray(fn(s), dtype=float), np.shape(s))


class BumpShape(Shape):
    """(4 s (1 − s))^p: the Shape of bump_shape, whose derivatives are the ones hil.ident.bumps
    writes out (sympy's own code for them); sympy derives only an order the table lacks."""

    def __init__(self, power: int) -> None:
        self.power, self.label, self._cache = power, f"(4s(1-s))^{power}", {}
        self.polynomial_degree = 2 * power  # of the expanded (4 s (1 − s))^p

    @functools.cached_property
    def expr(self) -> sympy.Expr:
        _import_sympy()
        return sympy.expand((4 * S * (1 - S)) ** self.power)

    def derivative(self, order: int) -> Callable[[np.ndarray], np.ndarray]:
        written = WRITTEN_BUMP_DERIVATIVES.get((self.power, order))
        if order not in self._cache and written is not None:
            self._cache[order] = _on_array(written)
        return super().derivative(order)


@dataclass(frozen=True, eq=False)
class ModulatingFunction:
    """f(t) = g((t − a)/(b − a)) on the support [a, b] (s), zero elsewhere."""
    shape: Shape
    support_s: tuple[float, float]

    @property
    def label(self) -> str:
        return self.shape.label

    def derivative(self, order: int, t_s: np.ndarray) -> np.ndarray:
        """f⁽ᵒʳᵈᵉʳ⁾(t) in 1/sᵒʳᵈᵉʳ for t inside the support (caller keeps t within it)."""
        a, b = self.support_s
        width = b - a
        return self.shape.derivative(order)((np.asarray(t_s, dtype=float) - a) / width) / width ** order


def expression_function(text: str, window_s: tuple[float, float], degree: int) -> ModulatingFunction:
    """A typed function of t (e.g. ``t*(t-20)*exp(-t)``) on the whole window, checked by eq. (2)."""
    t0, tk = _check_window(window_s)
    expr_t = parse_expression(text)  # imports sympy
    t0_exact, width_exact = sympy.nsimplify(t0), sympy.nsimplify(tk - t0)
    shape = Shape(sympy.expand_power_base(expr_t.subs(T, t0_exact + width_exact * S)), text)
    shape.check_end_conditions(degree)
    return ModulatingFunction(shape, (t0, tk))


def expression_functions(texts: Sequence[str], window_s: tuple[float, float],
                         degree: int) -> list[ModulatingFunction]:
    """Several typed functions on one window."""
    return [expression_function(text, window_s, degree) for text in texts]


@functools.lru_cache(maxsize=16)
def bump_shape(power: int) -> Shape:
    """(4 s (1 − s))^p: peak 1 at s = ½, derivatives of order < p vanish at both ends."""
    return BumpShape(power)


def default_bump_power(degree: int) -> int:
    """Order of the default compact bumps: p = n + 2 (f ∈ Cⁿ⁺¹, smooth enough to damp noise)."""
    return degree + 2


def compact_support_family(window_s: tuple[float, float], degree: int, count: int | None = None,
                           width_s: float | None = None, power: int | None = None,
                           overlap: float = 0.75, grid_step_s: float | None = None
                           ) -> list[ModulatingFunction]:
    """Translated bumps (4 s (1 − s))^p on overlapping sub-windows of [t0, tk] (the robust default).

    width_s: support of each bump (default: a quarter of the window); overlap: fraction of a support
    shared with the next bump (0.75: stride = width/4, so every instant is covered by four
    functions); count: if given, the stride is chosen to place exactly ``count`` bumps from t0 to
    tk; grid_step_s: if given, supports are snapped to that sample grid (starting at t0).
    """
    t0, tk = _check_window(window_s)
    length = tk - t0
    width = length / 4.0 if width_s is None else float(width_s)
    if not 0.0 < width <= length:
        raise ModulatingFunctionError(f"compact support width {width:g} s outside (0, {length:g}] s")
    if not 0.0 <= overlap < 1.0:
        raise ModulatingFunctionError(f"overlap {overlap} outside [0, 1)")
    if count is None:
        stride = width * (1.0 - overlap)
        count = 1 + int(math.floor((length - width) / stride + 1e-9))
    count = max(int(count), 1)
    starts = np.linspace(t0, tk - width, count) if count > 1 else np.array([t0 + (length - width) / 2])
    if grid_step_s:
        # Supports on samples of a uniform grid share their quadrature weights (modulating.py).
        width = math.floor(width / grid_step_s + 1e-9) * grid_step_s
        last = math.floor((tk - t0 - width) / grid_step_s + 1e-9)
        starts = t0 + np.minimum(np.round((starts - t0) / grid_step_s), last) * grid_step_s
    shape = bump_shape(default_bump_power(degree) if power is None else power)
    shape.check_end_conditions(degree)
    return [ModulatingFunction(shape, (float(a), float(a) + width)) for a in starts]


def loeb_cahen_family(window_s: tuple[float, float], degree: int, count: int,
                      power: int | None = None) -> list[ModulatingFunction]:
    """s^p (1 − s)^q on the whole window, (p, q) = (n + j, n + count − 1 − j) + extra, j < count."""
    t0, tk = _check_window(window_s)
    base = degree if power is None else max(power, degree)
    _import_sympy()
    functions = []
    for j in range(count):
        p, q = base + j, base + count - 1 - j
        shape = Shape(S ** p * (1 - S) ** q, f"s^{p}(1-s)^{q}")
        shape.check_end_conditions(degree)
        functions.append(ModulatingFunction(shape, (t0, tk)))
    return functions


def hartley_family(window_s: tuple[float, float], degree: int, count: int,
                   power: int | None = None) -> list[ModulatingFunction]:
    """Hartley modulating functions h_m, m = 0 … count−1, of order N = power (default n + 1).

    h_m(s) = Σ_{j=0..N} (−1)^j C(N, j) cas(2π (N + m − j) s); the alternating binomial sum is an
    N-th finite difference, so h_m⁽ⁱ⁾ vanishes at s = 0 and 1 for i < N.
    """
    t0, tk = _check_window(window_s)
    order = degree + 1 if power is None else max(power, degree)
    _import_sympy()
    functions = []
    for m in range(count):
        expr = sum((-1) ** j * sympy.binomial(order, j)
                   * (sympy.cos(2 * sympy.pi * (order + m - j) * S)
                      + sympy.sin(2 * sympy.pi * (order + m - j) * S)) for j in range(order + 1))
        shape = Shape(expr, f"hartley(N={order}, m={m})")
        shape.check_end_conditions(degree)
        functions.append(ModulatingFunction(shape, (t0, tk)))
    return functions


def _check_window(window_s: tuple[float, float]) -> tuple[float, float]:
    t0, tk = (float(x) for x in window_s)
    if not (math.isfinite(t0) and math.isfinite(tk)) or tk <= t0:
        raise ModulatingFunctionError(f"window [{t0}, {tk}] s is empty or not finite")
    return t0, tk
