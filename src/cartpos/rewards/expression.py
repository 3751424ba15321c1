"""Reward expressions: parsed with :mod:`ast` against a whitelist, compiled to a program.

A reward expression is a Python expression over the transition names ``x, v, V, x_next,
v_next, r, dt`` (see :data:`cartpos.rewards.TRANSITION_ARGS`), for example
``-(x_next - r)**2 - 0.1*V**2``. Allowed:

* numbers (``int`` or ``float`` literals; all arithmetic is in double precision), and the
  constants ``pi`` and ``e``;
* the seven names;
* ``+ - * / **``, unary ``-`` and ``+``;
* ``abs(a)``, ``min(a, b, ...)``, ``max(a, b, ...)``;
* ``exp, log, log1p, expm1, sqrt, tanh, sin, cos, floor, ceil, sign`` of one argument,
  ``atan2(y, x)``, ``hypot(a, b)`` and ``clip(a, lo, hi)``;
* comparisons ``< <= > >= == !=`` (chains allowed), giving 1.0 or 0.0;
* ``a if c else b``, ``and``, ``or``, ``not`` (Python's truth rule: 0.0 is false).

Nothing else: no other names, calls, attributes, indexing, strings, ``%`` or ``//``; at most
:data:`MAX_DEPTH` levels of nesting (a flat chain such as ``a + b - c + ...`` is one level) and
:data:`MAX_INSTRUCTIONS` operations. The text is
never evaluated by Python: :func:`compile_expression` walks the checked tree and emits a
:class:`~cartpos.rewards.program.Program` (constant sub-expressions folded with the program's
own operations), which both engines run with the same interpreter. :func:`canonical_expression`
gives ``ast.unparse`` of the tree, so spacing and redundant parentheses do not change a
config's ``record_id``. The semantics of each operation are in :mod:`cartpos.rewards.program`.
"""

from __future__ import annotations

import ast
import functools
import math
import sys

from cartpos.errors import ConfigError
from cartpos.rewards import program as P

NAMES: tuple[str, ...] = ("x", "v", "V", "x_next", "v_next", "r", "dt")
"""The names an expression may use, in register order (:data:`TRANSITION_ARGS`)."""

MAX_LENGTH = 2000
"""Longest expression accepted, in characters."""

MAX_INSTRUCTIONS = 1000
"""Most instructions a compiled expression may have."""

MAX_DEPTH = 100
"""Deepest nesting of operations accepted (``not not ... x`` counts one level per ``not``).

A flat chain of one precedence level (``a + b - c + ...``, ``a * b / c * ...``; ``and`` /
``or`` chains, comparison chains) is one level however long it is: Python nests it as a
left-leaning tree, but nothing in it is nested as written. Its length is bounded by
:data:`MAX_INSTRUCTIONS` instead."""

_CHAINS = ((ast.Add, ast.Sub), (ast.Mult, ast.Div))
"""Operator families whose left-leaning chains count as one level of nesting."""

_BINOPS = {ast.Add: P.OP_ADD, ast.Sub: P.OP_SUB, ast.Mult: P.OP_MUL, ast.Div: P.OP_DIV,
           ast.Pow: P.OP_POW}
_CMPOPS = {ast.Lt: P.OP_LT, ast.LtE: P.OP_LE, ast.Gt: P.OP_GT, ast.GtE: P.OP_GE,
           ast.Eq: P.OP_EQ, ast.NotEq: P.OP_NE}
_FUNCS = {**{name: op for name, (op, _) in P.FUNCTION_OPS.items()}, "min": P.OP_MIN,
          "max": P.OP_MAX}
_ARITY = {name: n for name, (_, n) in P.FUNCTION_OPS.items()}
_FUNC_NAMES = ", ".join(_FUNCS)
_SYMBOLS = {ast.Mod: "%", ast.FloorDiv: "//", ast.MatMult: "@", ast.BitAnd: "&",
            ast.BitOr: "|", ast.BitXor: "^", ast.LShift: "<<", ast.RShift: ">>",
            ast.Invert: "~", ast.Is: "is", ast.IsNot: "is not", ast.In: "in",
            ast.NotIn: "not in"}
_NODES = {ast.Attribute: "attribute access", ast.Subscript: "indexing", ast.Lambda: "lambda",
          ast.NamedExpr: "assignment (:=)", ast.Tuple: "a tuple", ast.List: "a list",
          ast.Dict: "a dict", ast.Set: "a set", ast.JoinedStr: "an f-string",
          ast.ListComp: "a comprehension", ast.SetComp: "a comprehension",
          ast.DictComp: "a comprehension", ast.GeneratorExp: "a generator",
          ast.Starred: "unpacking (*)", ast.Await: "await", ast.Yield: "yield",
          ast.YieldFrom: "yield", ast.Slice: "slicing"}
_ALLOWED = "numbers, pi, e, the names, + - * / **, the functions, comparisons, and/or/not, " \
           "a if c else b"


class _Refused(Exception):
    """A node outside the whitelist (internal: becomes a one-line ConfigError)."""

    def __init__(self, node: ast.AST | None, problem: str) -> None:
        super().__init__(problem)
        self.node = node
        self.problem = problem


def _where(text: str, node: ast.AST | None) -> str:
    """``at column C ('segment')`` of ``node`` in ``text`` (1-based, in characters)."""
    if node is None or not hasattr(node, "col_offset"):
        return ""
    lines = text.splitlines() or [""]
    line = lines[node.lineno - 1] if node.lineno <= len(lines) else ""
    col = len(line.encode("utf-8")[:node.col_offset].decode("utf-8", "replace")) + 1
    segment = ast.get_source_segment(text, node)
    place = f"column {col}" if node.lineno == 1 else f"line {node.lineno}, column {col}"
    return f" at {place} ({segment!r})" if segment else f" at {place}"


def _fail(text: str, problem: str, node: ast.AST | None = None,
          what: str = "reward expression") -> ConfigError:
    return ConfigError(f"bad {what} {text!r}{_where(text, node)}: {problem}")


def _too_deep(text: str, what: str) -> ConfigError:
    short = text if len(text) <= 60 else text[:60] + "..."
    return ConfigError(f"bad {what} {short!r}: nested too deeply (at most {MAX_DEPTH} levels)")


def _same_chain(parent: ast.AST, child: ast.AST) -> bool:
    """Whether ``child`` continues ``parent``'s flat chain (its left operand, same family)."""
    if not (isinstance(parent, ast.BinOp) and isinstance(child, ast.BinOp)
            and child is parent.left):
        return False
    return any(isinstance(parent.op, fam) and isinstance(child.op, fam) for fam in _CHAINS)


def _depth(tree: ast.AST) -> int:
    """Deepest nesting of expression nodes below ``tree`` (iteratively: no recursion).

    The left operand of a binary operation of the same family (:data:`_CHAINS`) stays at its
    parent's level, so a flat chain ``x + 0 + 0 + ...`` is one level (see :data:`MAX_DEPTH`).
    """
    deepest = 0
    stack = [(tree, 0)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        if deepest > MAX_DEPTH:
            return deepest
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.expr):
                stack.append((child, d if _same_chain(node, child) else d + 1))
    return deepest


def _operations(tree: ast.AST) -> int:
    """How many operations ``tree`` writes (iteratively): at least its program's length.

    One per binary or unary operation, call argument beyond the first of ``min`` / ``max``
    (one for any other call), comparison, ``and`` / ``or`` operand beyond the first, and
    conditional expression; constant folding may compile it to fewer.
    """
    n = 0
    for node in ast.walk(tree):
        if isinstance(node, (ast.BinOp, ast.UnaryOp, ast.IfExp)):
            n += 1
        elif isinstance(node, ast.Call):
            n += max(1, len(node.args) - 1)
        elif isinstance(node, ast.Compare):
            n += 2 * len(node.ops) - 1
        elif isinstance(node, ast.BoolOp):
            n += len(node.values) - 1
    return n


class _deep_recursion:
    """Raise the recursion limit for the recursive walks of a tree, then restore it.

    The check, the code generation and ``ast.unparse`` recurse once per AST level, and a flat
    chain of up to :data:`MAX_INSTRUCTIONS` operations is as many levels deep.
    """

    LIMIT = 20 * MAX_INSTRUCTIONS + 20 * MAX_DEPTH

    def __enter__(self) -> None:
        self.old = sys.getrecursionlimit()
        sys.setrecursionlimit(max(self.old, self.LIMIT + self.old))

    def __exit__(self, *exc) -> None:
        sys.setrecursionlimit(self.old)


def parse_expression(text: str, names: tuple[str, ...] = NAMES,
                     what: str = "reward expression") -> ast.Expression:
    """Parse ``text`` and check every node against the whitelist.

    Parameters
    ----------
    text : str
        The expression.
    names : tuple of str
        The transition names it may use (a subset of :data:`NAMES`; a potential uses
        ``x, v, r``).
    what : str
        What the expression is, for messages.

    Raises
    ------
    ConfigError
        One line naming the expression, the problem and its column.
    """
    if not isinstance(text, str):
        raise ConfigError(f"a {what} must be a string, got {text!r}")
    src = text.strip()
    if not src:
        raise ConfigError(f"bad {what} '': it is empty; give for example "
                          + ("'-(x_next - r)**2 - 0.1*V**2'" if names == NAMES else
                             "'-abs(x - r)'"))
    if len(src) > MAX_LENGTH:
        raise ConfigError(f"bad {what} of {len(src)} characters: at most "
                          f"{MAX_LENGTH} are allowed")
    try:
        tree = ast.parse(src, mode="eval")
    except SyntaxError as exc:
        col = f" at column {exc.offset}" if exc.offset else " at the end"
        short = src if len(src) <= 80 else src[:80] + "..."
        raise ConfigError(f"bad {what} {short!r}{col}: {exc.msg}") from None
    except (RecursionError, MemoryError):
        raise _too_deep(src, what) from None
    n_ops = _operations(tree.body)
    if n_ops > MAX_INSTRUCTIONS:
        short = src if len(src) <= 60 else src[:60] + "..."
        raise ConfigError(f"bad {what} {short!r}: too long ({n_ops:,} operations, more than "
                          f"the {MAX_INSTRUCTIONS} allowed)")
    if _depth(tree.body) > MAX_DEPTH:
        raise _too_deep(src, what)
    try:
        with _deep_recursion():
            _check(tree.body, names)
    except _Refused as exc:
        raise _fail(src, exc.problem, exc.node, what) from None
    return tree


def _check(node: ast.AST, names: tuple[str, ...] = NAMES) -> None:
    """Raise :class:`_Refused` at the first node outside the whitelist (depth first)."""
    _check_node(node, names)
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.expr) and not (isinstance(node, ast.Call) and
                                                child is node.func):
            _check(child, names)


def _check_node(node: ast.AST, names: tuple[str, ...]) -> None:
    """Raise :class:`_Refused` if ``node`` itself is outside the whitelist."""
    check = _NODE_CHECKS.get(type(node))
    if check is not None:
        check(node, names)
    elif not isinstance(node, (ast.BoolOp, ast.IfExp)):
        what = _NODES.get(type(node), type(node).__name__)
        raise _Refused(node, f"{what} is not allowed (allowed: {_ALLOWED})")


def _check_constant(node: ast.Constant, names: tuple[str, ...]) -> None:
    """A literal: a finite int or float (a bool, a string or ``1e999`` is refused)."""
    if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
        raise _Refused(node, f"only numbers are allowed, not {node.value!r}")
    try:
        finite = math.isfinite(float(node.value))
    except OverflowError:
        finite = False
    if not finite:
        raise _Refused(node, "number too large for a float")


def _check_name(node: ast.Name, names: tuple[str, ...]) -> None:
    """A name: one of ``names`` or a constant (a function's name alone is refused)."""
    if node.id in _FUNCS:
        raise _Refused(node, f"{node.id} is a function: call it, as in {node.id}("
                             f"{names[-1] if names != NAMES else 'x_next'})")
    if node.id not in names and node.id not in P.CONSTANTS:
        extra = "" if names == NAMES else " (a potential is a function of the state)"
        raise _Refused(node, f"unknown name {node.id!r}{extra} (allowed names: "
                             f"{', '.join(names)}, and the constants pi, e)")


def _check_binop(node: ast.BinOp, names: tuple[str, ...]) -> None:
    """A binary operator: ``+ - * / **``."""
    if type(node.op) not in _BINOPS:
        raise _Refused(node, f"operator {_SYMBOLS.get(type(node.op), '?')!r} is not "
                             "allowed (allowed: + - * / **)")


def _check_unaryop(node: ast.UnaryOp, names: tuple[str, ...]) -> None:
    """A unary operator: ``-``, ``+``, ``not``."""
    if not isinstance(node.op, (ast.USub, ast.UAdd, ast.Not)):
        raise _Refused(node, f"operator {_SYMBOLS.get(type(node.op), '?')!r} is not "
                             "allowed (allowed unary: -, +, not)")


def _check_compare(node: ast.Compare, names: tuple[str, ...]) -> None:
    """A comparison (chain): ``< <= > >= == !=``."""
    for op in node.ops:
        if type(op) not in _CMPOPS:
            raise _Refused(node, f"comparison {_SYMBOLS.get(type(op), '?')!r} is not "
                                 "allowed (allowed: < <= > >= == !=)")


def _check_call(node: ast.Call, names: tuple[str, ...]) -> None:
    """A call of a whitelisted function by name, with plain arguments of its arity."""
    name = node.func.id if isinstance(node.func, ast.Name) else None
    if name in P.CONSTANTS:
        raise _Refused(node, f"{name} is a constant, not a function")
    if name not in _FUNCS:
        what = f"unknown function {name!r}" if name else \
            f"calling {ast.unparse(node.func)!r} is not allowed"
        raise _Refused(node, f"{what} (allowed: {_FUNC_NAMES})")
    if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
        raise _Refused(node, f"{name}() takes plain arguments only")
    n = len(node.args)
    if name in _ARITY and n != _ARITY[name]:
        want = _ARITY[name]
        raise _Refused(node, f"{name}() takes {want} argument{'s' if want > 1 else ''}, "
                             f"got {n}")
    if name not in _ARITY and n < 2:
        raise _Refused(node, f"{name}() takes at least 2 arguments, got {n}")


_NODE_CHECKS = {ast.Constant: _check_constant, ast.Name: _check_name, ast.BinOp: _check_binop,
                ast.UnaryOp: _check_unaryop, ast.Compare: _check_compare, ast.Call: _check_call}
"""The check of each node type that has one (``BoolOp`` and ``IfExp`` need none)."""


@functools.lru_cache(maxsize=512)
def canonical_expression(text: str, names: tuple[str, ...] = NAMES,
                         what: str = "reward expression") -> str:
    """The canonical form of a valid expression: ``ast.unparse`` of its tree.

    Examples
    --------
    >>> canonical_expression("-(x_next-r)**2   - 0.1*V**2")
    '-(x_next - r) ** 2 - 0.1 * V ** 2'
    """
    tree = parse_expression(text, names, what)
    with _deep_recursion():
        return ast.unparse(tree)


# ---------------------------------------------------------------------- code generation
# An operand is ("arg", i), ("const", value) or ("tmp", k): a transition register, a
# constant (placed after the arguments at the end) or the result of instruction k.

_BOOLEAN = frozenset({P.OP_LT, P.OP_LE, P.OP_GT, P.OP_GE, P.OP_EQ, P.OP_NE, P.OP_NOT,
                      P.OP_IN_OO, P.OP_IN_OC, P.OP_IN_CO, P.OP_IN_CC})
_RANGES = {(ast.Lt, ast.Lt): P.OP_IN_OO, (ast.Lt, ast.LtE): P.OP_IN_OC,
           (ast.LtE, ast.Lt): P.OP_IN_CO, (ast.LtE, ast.LtE): P.OP_IN_CC}
_FLIPPED = {ast.Gt: ast.Lt, ast.GtE: ast.LtE}


class _Emitter:
    """Post-order code generation with constant folding.

    Instructions are ``(op, a, b, c)`` with operand tuples (``c`` an operand for
    :data:`~cartpos.rewards.program.THREE_OPERANDS`, else an int). ``invariant[k]``: the
    result of instruction ``k`` depends on ``r``, ``dt`` and constants only; ``boolean[k]``:
    it is 0.0 or 1.0.
    """

    def __init__(self) -> None:
        self.ins: list[tuple[int, tuple, tuple, object]] = []
        self.invariant: list[bool] = []
        self.boolean: list[bool] = []

    def _invariant(self, operand: tuple) -> bool:
        kind, value = operand
        if kind == "arg":
            return value >= 5  # r, dt
        return kind == "const" or self.invariant[value]

    def _boolean(self, operand: tuple) -> bool:
        kind, value = operand
        if kind == "const":
            return value in (0.0, 1.0)
        return kind == "tmp" and self.boolean[value]

    def _append(self, op: int, a: tuple, b: tuple, c: object, node: ast.AST | None) -> tuple:
        if len(self.ins) >= MAX_INSTRUCTIONS:
            raise _Refused(node, f"too long (more than {MAX_INSTRUCTIONS} operations)")
        operands = (a, b, c) if op in P.THREE_OPERANDS else (a, b)
        self.ins.append((op, a, b, c))
        self.invariant.append(all(self._invariant(o) for o in operands))
        self.boolean.append(op in _BOOLEAN or (op in (P.OP_AND, P.OP_OR) and
                                               self._boolean(a) and self._boolean(b)))
        return ("tmp", len(self.ins) - 1)

    def emit(self, op: int, a: tuple, b: tuple | None = None, c: int = 0,
             node: ast.AST | None = None) -> tuple:
        """Append ``op(a, b)`` (``b`` omitted: a unary operation), or fold it if constant."""
        if a[0] == "const" and (b is None or b[0] == "const"):
            return ("const", P.apply_op(op, a[1], 0.0 if b is None else b[1], c))
        return self._append(op, a, ("arg", 0) if b is None else b, c, node)

    def emit3(self, op: int, a: tuple, b: tuple, c: tuple, node: ast.AST) -> tuple:
        """Append a three-operand operation, or fold it if constant."""
        if op == P.OP_SELECT:
            if a[0] == "const":
                return b if a[1] != 0.0 else c
            if b == ("const", 1.0) and c == ("const", 0.0) and self._boolean(a):
                return a
            if b == ("const", 0.0) and c == ("const", 1.0):
                return self.emit(P.OP_NOT, a, node=node)
        elif a[0] == b[0] == c[0] == "const":
            return ("const", P.apply_op3(op, a[1], b[1], c[1]))
        return self._append(op, a, b, c, node)

    def power(self, base: tuple, exponent: tuple, node: ast.AST) -> tuple:
        if exponent[0] == "const":
            e = exponent[1]
            if math.isfinite(e) and abs(e) <= P.MAX_INT_EXPONENT and e == math.floor(e):
                n = int(e)
                if n == 0:
                    return ("const", 1.0)
                if n == 1:
                    return base
                return self.emit(P.OP_IPOW, base, c=n, node=node)
        return self.emit(P.OP_POW, base, exponent, node=node)

    def compare(self, n: ast.Compare) -> tuple:
        ops = [type(op) for op in n.ops]
        if len(ops) == 2:
            items = [n.left, *n.comparators]
            if ops[0] in _FLIPPED and ops[1] in _FLIPPED:  # hi > b > lo is lo < b < hi
                ops = [_FLIPPED[ops[1]], _FLIPPED[ops[0]]]
                items.reverse()
            op = _RANGES.get(tuple(ops))
            if op is not None:
                a, b, c = (self.node(i) for i in items)
                return self.emit3(op, a, b, c, n)
        left = self.node(n.left)
        acc = None
        for op, comp in zip(n.ops, n.comparators, strict=True):
            right = self.node(comp)
            t = self.emit(_CMPOPS[type(op)], left, right, node=n)
            acc = t if acc is None else self.emit(P.OP_AND, acc, t, node=n)
            left = right
        return acc

    def node(self, n: ast.AST) -> tuple:
        if isinstance(n, ast.Constant):
            return ("const", float(n.value))
        if isinstance(n, ast.Name):
            if n.id in P.CONSTANTS:
                return ("const", P.CONSTANTS[n.id])
            return ("arg", NAMES.index(n.id))
        if isinstance(n, ast.BinOp):
            left, right = self.node(n.left), self.node(n.right)
            if isinstance(n.op, ast.Pow):
                return self.power(left, right, n)
            return self.emit(_BINOPS[type(n.op)], left, right, node=n)
        if isinstance(n, ast.UnaryOp):
            a = self.node(n.operand)
            if isinstance(n.op, ast.UAdd):
                return a
            return self.emit(P.OP_NEG if isinstance(n.op, ast.USub) else P.OP_NOT, a, node=n)
        if isinstance(n, ast.BoolOp):
            op = P.OP_AND if isinstance(n.op, ast.And) else P.OP_OR
            acc = self.node(n.values[0])
            for value in n.values[1:]:
                acc = self.emit(op, acc, self.node(value), node=n)
            return acc
        if isinstance(n, ast.Compare):
            return self.compare(n)
        if isinstance(n, ast.IfExp):
            test, body, orelse = self.node(n.test), self.node(n.body), self.node(n.orelse)
            return self.emit3(P.OP_SELECT, test, body, orelse, n)
        assert isinstance(n, ast.Call), n  # the whitelist admits nothing else
        args = [self.node(a) for a in n.args]
        op = _FUNCS[n.func.id]
        arity = _ARITY.get(n.func.id)
        if arity == 1:
            return self.emit(op, args[0], node=n)
        if arity == 2:
            return self.emit(op, args[0], args[1], node=n)
        if arity == 3:
            return self.emit3(op, args[0], args[1], args[2], n)
        acc = args[0]
        for a in args[1:]:
            acc = self.emit(op, acc, a, node=n)
        return acc

    def schedule(self, result: tuple) -> list[int]:
        """Instructions the result needs, invariant ones first, each group in order."""
        live = [False] * len(self.ins)
        stack = [result]
        while stack:
            kind, value = stack.pop()
            if kind == "tmp" and not live[value]:
                live[value] = True
                op, a, b, c = self.ins[value]
                stack += [a, b] + ([c] if op in P.THREE_OPERANDS else [])
        keep = [k for k in range(len(self.ins)) if live[k]]
        return [k for k in keep if self.invariant[k]] + \
            [k for k in keep if not self.invariant[k]]


def _key(value: float) -> str:
    return float.hex(value)


@functools.lru_cache(maxsize=512)
def compile_expression(text: str, names: tuple[str, ...] = NAMES,
                       what: str = "reward expression") -> P.Program:
    """Check ``text`` and compile it to a :class:`~cartpos.rewards.program.Program`.

    Raises
    ------
    ConfigError
        One line naming the expression, the problem and its column.

    Examples
    --------
    >>> prog = compile_expression("-(x_next - r)**2 - 0.1*V**2")
    >>> prog.scorer()(0.0, 0.0, 1.0, 8.0, 0.0, 10.0, 0.2)
    -4.1
    """
    tree = parse_expression(text, names, what)
    em = _Emitter()
    try:
        with _deep_recursion():
            canon = ast.unparse(tree)
            result = em.node(tree.body)
    except _Refused as exc:
        raise _fail(canon, exc.problem, exc.node, what) from None
    order = em.schedule(result)
    slot = {old: new for new, old in enumerate(order)}
    values: list[float] = []
    consts: dict[str, int] = {}

    def operands(op: int, a, b, c) -> list:
        return [a, b, c] if op in P.THREE_OPERANDS else [a, b]

    for k in order:  # constants first: their count fixes where instruction registers start
        for operand in operands(*em.ins[k]):
            if operand[0] == "const" and _key(operand[1]) not in consts:
                consts[_key(operand[1])] = len(values)
                values.append(operand[1])
    if result[0] == "const" and _key(result[1]) not in consts:
        consts[_key(result[1])] = len(values)
        values.append(result[1])
    first = P.N_ARGS + len(values)

    def reg(operand) -> int:
        kind, value = operand
        if kind == "arg":
            return value
        if kind == "tmp":
            return first + slot[value]
        return P.N_ARGS + consts[_key(value)]

    n_pro = sum(em.invariant[k] for k in order)
    code = [len(order), first, reg(result), n_pro]
    for k in order:
        op, a, b, c = em.ins[k]
        code += [op, reg(a), reg(b), reg(c) if op in P.THREE_OPERANDS else int(c)]
    image = (0.0,) * P.N_ARGS + tuple(values) + (0.0,) * len(order)
    return P.Program(text=canon, code=tuple(code), image=image)
