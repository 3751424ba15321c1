"""Reward programs: a compiled reward expression and the one interpreter both engines run.

A reward expression (:mod:`cartpos.rewards.expression`) compiles to a :class:`Program`, a short
list of register instructions. :func:`run_program` interprets it. The reference engine calls
:func:`run_program` as plain Python; the compiled engine calls numba's compilation of this very
function (:func:`cartpos.learn.engine.jitted.jit_same`), so both perform the same floating-point
operations in the same order and agree to the bit. Every operation is total: nothing raises,
whatever the operands (a division by zero gives ``inf`` or NaN as IEEE 754 says), so a bad
value shows up as a non-finite reward, which both engines refuse at the same transition.

Layout
------
``regs`` (float64): registers ``0 .. 6`` hold the transition ``x, v, V, x_next, v_next, r,
dt`` (:data:`N_ARGS`), then come the constants, then one register per instruction.
:attr:`Program.image` is their initial content.

``code`` (int64): a header ``n, first, result, n_prologue`` (instruction count, register of
instruction 0, register holding the value, instructions that depend on ``r``, ``dt`` and
constants only), then :data:`WIDTH` integers per instruction ``op, a, b, c``: instruction
``k`` writes ``op(regs[a], regs[b])`` to register ``first + k``. For :data:`OP_SELECT` and the
range tests (:data:`OP_IN_OO` ...) ``c`` is the register of the third operand; for
:data:`OP_IPOW` it is the integer exponent; otherwise it is unused.

The first ``n_prologue`` instructions (:func:`run_prologue`) depend on the run only: the
compiled engine runs them once per run, :func:`run_body` once per transition. The reference
runs both, in this order, on every call (:func:`run_program`): the same operations on the same
values, so the same bits.

Semantics of the operations
---------------------------
``+ - * /`` and unary ``-``, ``abs``: IEEE 754 double precision, ``a / 0`` is ``+-inf`` and
``0 / 0`` NaN. ``min(a, b)`` is ``b if b < a else a`` and ``max(a, b)`` is ``b if b > a else
a`` (Python's rule). Comparisons give 1.0 or 0.0. ``a and b``, ``a or b``, ``not a`` and
``b if a else c`` follow Python's truth rule (0.0 is false, NaN is true) and give one of their
operands. ``a ** n`` with an integer ``|n| <=`` :data:`MAX_INT_EXPONENT` is ``n`` repeated
multiplications (``1 / (...)`` for ``n < 0``, 1.0 for ``n = 0``); any other ``a ** b`` is the
C library's ``pow``, except that a negative base with a non-integer exponent gives NaN, zero
to a negative power ``inf``, and a result beyond ``exp(`` :data:`LOG_POW_MAX` ``)`` is
``+-inf``.

``exp, log, log1p, expm1, sqrt, tanh, sin, cos, floor, ceil, atan2, hypot`` are the C math
library's functions (:mod:`cartpos.rewards.libm`), called by both engines; a domain error
gives NaN (``log(-1)``, ``sqrt(-1)``), a pole or an overflow ``+-inf``, never an exception.
``sign(a)`` is 1.0, -1.0, or ``a`` itself for a zero or NaN; ``clip(a, lo, hi)`` is ``min(max(a,
lo), hi)`` by the rule above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cartpos.rewards.libm import (
    c_atan2,
    c_ceil,
    c_cos,
    c_exp,
    c_expm1,
    c_floor,
    c_hypot,
    c_log,
    c_log1p,
    c_sin,
    c_sqrt,
    c_tanh,
)

N_ARGS = 7
"""Registers holding the transition: x, v, V, x_next, v_next, r, dt."""

HEADER = 4
"""Integers before the first instruction: count, first register, result, prologue length."""

WIDTH = 4
"""Integers per instruction: op, a, b, c."""

JIT_OPTIONS = {"_nrt": False, "error_model": "numpy"}
"""numba options :func:`cartpos.learn.engine.jitted.jit_same` compiles this module's functions with:
no reference counting (they only index the arrays they are given, so a call from the kernel
costs no atomic operations) and IEEE division without a zero check (:func:`divide` tests for
zero itself, so the result is the same)."""

JIT_INLINE = ("apply_op", "apply_op3")
"""Functions numba inlines where they are called (one dispatch per instruction, no call)."""

MAX_INT_EXPONENT = 64
"""Largest ``|n|`` for which ``a ** n`` is repeated multiplication."""

LOG_POW_MAX = 709.78
"""``b log|a|`` beyond which ``a ** b`` is taken as an overflow (``log`` of the float max
is 709.7827...; the margin makes the test exact in both engines)."""

(OP_ADD, OP_SUB, OP_MUL, OP_DIV, OP_POW, OP_IPOW, OP_NEG, OP_ABS, OP_MIN, OP_MAX, OP_LT, OP_LE,
 OP_GT, OP_GE, OP_EQ, OP_NE, OP_AND, OP_OR, OP_NOT, OP_EXP, OP_LOG, OP_LOG1P, OP_EXPM1, OP_SQRT,
 OP_TANH, OP_SIN, OP_COS, OP_FLOOR, OP_CEIL, OP_SIGN, OP_ATAN2, OP_HYPOT, OP_SELECT, OP_IN_OO,
 OP_IN_OC, OP_IN_CO, OP_IN_CC, OP_CLIP) = range(38)
"""Operation codes. ``OP_IN_OO(a, b, c)`` is ``a < b < c`` (1.0 or 0.0), ``OP_IN_OC``
``a < b <= c``, ``OP_IN_CO`` ``a <= b < c``, ``OP_IN_CC`` ``a <= b <= c``; ``OP_CLIP(a, b,
c)`` is ``clip(a, b, c)``. Every code from :data:`OP_SELECT` on has three operands."""

THREE_OPERANDS = (OP_SELECT, OP_IN_OO, OP_IN_OC, OP_IN_CO, OP_IN_CC, OP_CLIP)
"""Operations whose ``c`` is a register."""

FUNCTION_OPS: dict[str, tuple[int, int]] = {
    "abs": (OP_ABS, 1), "exp": (OP_EXP, 1), "log": (OP_LOG, 1), "log1p": (OP_LOG1P, 1),
    "expm1": (OP_EXPM1, 1), "sqrt": (OP_SQRT, 1), "tanh": (OP_TANH, 1), "sin": (OP_SIN, 1),
    "cos": (OP_COS, 1), "floor": (OP_FLOOR, 1), "ceil": (OP_CEIL, 1), "sign": (OP_SIGN, 1),
    "atan2": (OP_ATAN2, 2), "hypot": (OP_HYPOT, 2), "clip": (OP_CLIP, 3),
}
"""Functions of a fixed number of arguments: ``name -> (operation, arguments)`` (``min`` and
``max`` take two or more)."""

CONSTANTS: dict[str, float] = {"pi": math.pi, "e": math.e}
"""Named constants an expression may use."""


def divide(a: float, b: float) -> float:
    """``a / b`` without raising: ``+-inf`` for a non-zero ``a`` over zero, NaN for ``0 / 0``."""
    if b == 0.0:
        if a != a or a == 0.0:
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)
    return a / b


def int_power(a: float, n: int) -> float:
    """``a ** n`` for an integer ``n`` as ``|n|`` multiplications (then ``1 / .`` if n < 0)."""
    m = n if n > 0 else -n
    y = 1.0
    for _ in range(m):
        y = y * a
    if n < 0:
        return divide(1.0, y)
    return y


def is_integer(b: float) -> bool:
    """Whether the finite float ``b`` is a whole number."""
    if abs(b) >= 4503599627370496.0:  # 2^52: every float from here on is whole
        return True
    return float(int(b)) == b


def power(a: float, b: float) -> float:
    """``a ** b`` as both engines compute it (see the module notes); never raises."""
    if math.isfinite(b) and abs(b) <= MAX_INT_EXPONENT and is_integer(b):
        return int_power(a, int(b))
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.pow(a, b)  # IEEE special cases: defined, and Python raises nothing
    if a == 0.0:
        return 0.0 if b > 0.0 else math.inf
    whole = is_integer(b)
    if a < 0.0 and not whole:
        return math.nan
    if b * math.log(abs(a)) > LOG_POW_MAX:
        odd = whole and abs(b) < 9007199254740992.0 and int(b) % 2 != 0  # below 2^53
        return -math.inf if a < 0.0 and odd else math.inf
    return math.pow(a, b)


def sign(a: float) -> float:
    """``1.0`` for ``a > 0``, ``-1.0`` for ``a < 0``, else ``a`` itself (``+-0.0``, NaN)."""
    if a > 0.0:
        return 1.0
    if a < 0.0:
        return -1.0
    return a


def clip(a: float, lo: float, hi: float) -> float:
    """``min(max(a, lo), hi)`` with Python's rule for ``min`` and ``max`` (NaN ``a``: NaN)."""
    y = lo if lo > a else a
    return hi if hi < y else y


def apply_op(op: int, a: float, b: float, n: int) -> float:
    """Apply the two-operand operation ``op`` to ``a`` and ``b``.

    ``n`` is the exponent of :data:`OP_IPOW`; see :func:`apply_op3` for
    :data:`THREE_OPERANDS`. Arithmetic and logic here (inlined by numba where it is called:
    :data:`JIT_INLINE`), the functions from :data:`OP_EXP` on by :func:`function_op`, a
    call: a function numba inlines into one it inlines in turn costs more first-compile time
    than the call costs at run time, for ops that call the C library anyway (measured: less
    compile of the expression specialisation, the same training speed). A comparison is 1.0
    or 0.0 (``1.0 * (a < b)``: numba has no ``float`` of a bool); ``and`` and ``or`` give
    one of their values, as Python's do.
    """
    if op > OP_NOT:
        return function_op(op, a, b)
    if op == OP_ADD:
        return a + b
    if op == OP_SUB:
        return a - b
    if op == OP_MUL:
        return a * b
    if op == OP_IPOW:
        if n == 2:
            return a * a
        return int_power(a, n)
    if op == OP_NEG:
        return -a
    if op == OP_DIV:
        return divide(a, b)
    if op == OP_ABS:
        return abs(a)
    if op == OP_MIN:
        return b if b < a else a
    if op == OP_MAX:
        return b if b > a else a
    if op == OP_POW:
        return power(a, b)
    if op == OP_LT:
        return 1.0 * (a < b)
    if op == OP_LE:
        return 1.0 * (a <= b)
    if op == OP_GT:
        return 1.0 * (a > b)
    if op == OP_GE:
        return 1.0 * (a >= b)
    if op == OP_EQ:
        return 1.0 * (a == b)
    if op == OP_NE:
        return 1.0 * (a != b)
    if op == OP_AND:
        return b if a != 0.0 else a
    if op == OP_OR:
        return a if a != 0.0 else b
    return 1.0 * (a == 0.0)


def function_op(op: int, a: float, b: float) -> float:
    """:data:`OP_EXP` .. :data:`OP_HYPOT`: the functions of one or two arguments."""
    if op == OP_EXP:
        return c_exp(a)
    if op == OP_LOG:
        return c_log(a)
    if op == OP_SQRT:
        return c_sqrt(a)
    if op == OP_TANH:
        return c_tanh(a)
    if op == OP_LOG1P:
        return c_log1p(a)
    if op == OP_EXPM1:
        return c_expm1(a)
    if op == OP_SIN:
        return c_sin(a)
    if op == OP_COS:
        return c_cos(a)
    if op == OP_FLOOR:
        return c_floor(a)
    if op == OP_CEIL:
        return c_ceil(a)
    if op == OP_SIGN:
        return sign(a)
    if op == OP_ATAN2:
        return c_atan2(a, b)
    if op == OP_HYPOT:
        return c_hypot(a, b)
    return power(a, b)


def apply_op3(op: int, a: float, b: float, c: float) -> float:
    """Apply a three-operand operation: ``b if a else c`` or a range test of ``b``."""
    if op == OP_SELECT:
        return b if a != 0.0 else c
    if op == OP_CLIP:
        return clip(a, b, c)
    if op == OP_IN_OO:
        return 1.0 if a < b and b < c else 0.0
    if op == OP_IN_CC:
        return 1.0 if a <= b and b <= c else 0.0
    if op == OP_IN_OC:
        return 1.0 if a < b and b <= c else 0.0
    return 1.0 if a <= b and b < c else 0.0


def run_range(code, regs, lo: int, hi: int) -> None:
    """Run instructions ``lo .. hi - 1`` of ``code`` on the registers ``regs``.

    The result of each instruction is kept in a local as well, so an operand that is the
    previous result is not read back from ``regs``.
    """
    first = code[1]
    prev = -1
    y = 0.0
    j = HEADER + WIDTH * lo
    for k in range(lo, hi):
        op = code[j]
        ia = code[j + 1]
        ib = code[j + 2]
        a = y if ia == prev else regs[ia]
        b = y if ib == prev else regs[ib]
        if op >= OP_SELECT:
            ic = code[j + 3]
            y = apply_op3(op, a, b, y if ic == prev else regs[ic])
        else:
            y = apply_op(op, a, b, code[j + 3])
        prev = first + k
        regs[prev] = y
        j += WIDTH


def run_prologue(code, regs, r: float, dt: float) -> None:
    """Set ``r`` (m) and ``dt`` (s) and run the instructions that depend on nothing else."""
    regs[5] = r
    regs[6] = dt
    start = code[1] - code[1]  # 0 of the code's integer type: numba compiles run_range once
    run_range(code, regs, start, code[3])  # for it and run_body (not again for a literal 0)


def run_body(code, regs, x: float, v: float, V: float, x_next: float, v_next: float) -> float:
    """Set the transition and run the remaining instructions; return the reward.

    :func:`run_prologue` must have run on ``regs`` for this run's ``r`` and ``dt``.
    """
    regs[0] = x
    regs[1] = v
    regs[2] = V
    regs[3] = x_next
    regs[4] = v_next
    run_range(code, regs, code[3], code[0])
    return regs[code[2]]


def run_program(code, regs, x: float, v: float, V: float, x_next: float, v_next: float,
                r: float, dt: float) -> float:
    """Evaluate the program ``code`` on one transition, using the registers ``regs``.

    Parameters
    ----------
    code : sequence of int
        :attr:`Program.code` (a tuple or list in the reference, an ``int64`` array when
        compiled).
    regs : mutable sequence of float
        A copy of :attr:`Program.image` (constants in place), reused from call to call.
    x, v, V, x_next, v_next, r, dt : float
        The transition (m, m/s, V, m, m/s, m, s).

    Returns
    -------
    float
        The reward.
    """
    run_prologue(code, regs, r, dt)
    return run_body(code, regs, x, v, V, x_next, v_next)


@dataclass(frozen=True)
class Program:
    """A compiled reward expression (see the module notes for the layout).

    Attributes
    ----------
    text : str
        The canonical expression (``ast.unparse`` of the parsed tree).
    code : tuple of int
        Header and instructions.
    image : tuple of float
        Initial registers: the transition slots (0.0), the constants, the instruction slots.
    """

    text: str
    code: tuple[int, ...]
    image: tuple[float, ...]

    @property
    def n_instructions(self) -> int:
        """Number of instructions."""
        return self.code[0]

    @property
    def n_prologue(self) -> int:
        """Instructions that depend on ``r``, ``dt`` and constants only (once per run)."""
        return self.code[3]

    def scorer(self):
        """A reward of the whole transition ``score(x, v, V, x_next, v_next, r, dt)``.

        Each scorer owns its registers: use one per thread.
        """
        code = list(self.code)
        regs = list(self.image)

        def score(x: float, v: float, V: float, x_next: float, v_next: float, r: float,
                  dt: float) -> float:
            return run_program(code, regs, x, v, V, x_next, v_next, r, dt)

        return score
