"""A strict reader and interpreter for the URScript subset urik emits (test support).

``parse(text)`` checks UR's program text rules (one ``def`` in column 0, every other line
indented, ``end`` in column 0, ASCII, ``\\n`` line ends, final newline) plus our own layout
(indent = 2 spaces per block level, no blank lines, no tabs) and parses: def/end,
while/if/elif/else/end, ``[local|global] name = expr``, call statements, ``halt``, comments;
expressions with numbers (no exponent form), strings, True/False, names, list literals,
indexing, calls with positional and keyword arguments, + - * / %, comparisons, and/or/not.
Anything else raises :class:`ReadError` naming the line.

``Machine(program).run()`` executes it with recorded built-ins (servoj, movej, stopj, ...),
so tests count servoj samples by running the data lists, not by matching text.
``check_calls(program, catalogue)`` checks every call against the URScript catalogue.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["ReadError", "Program", "parse", "Machine", "Halt", "load_catalogue", "check_calls"]


class ReadError(Exception):
    pass


class Halt(Exception):
    pass


# ---------------------------------------------------------------- AST
@dataclass
class Num:
    value: float | int


@dataclass
class Str:
    value: str


@dataclass
class Bool:
    value: bool


@dataclass
class Name:
    id: str


@dataclass
class ListLit:
    items: list


@dataclass
class Index:
    target: Any
    index: Any


@dataclass
class Call:
    name: str
    args: list
    kwargs: list  # [(name, expr)]
    line: int = 0


@dataclass
class BinOp:
    op: str
    left: Any
    right: Any


@dataclass
class Unary:
    op: str
    operand: Any


@dataclass
class Assign:
    scope: str | None
    name: str
    value: Any
    line: int


@dataclass
class ExprStmt:
    call: Call
    line: int


@dataclass
class HaltStmt:
    line: int


@dataclass
class While:
    cond: Any
    body: list
    line: int


@dataclass
class If:
    branches: list  # [(cond | None, body)]
    line: int


@dataclass
class FuncDef:
    name: str
    params: list[str]
    body: list
    line: int


@dataclass
class Program:
    main: FuncDef
    comments: list[str] = field(default_factory=list)


# ---------------------------------------------------------------- tokenizer
_TOKEN = re.compile(r"""
    (?P<num>\d+\.\d+|\d+)(?![\w.])
  | (?P<str>"[^"\\\n]*")
  | (?P<name>[A-Za-z_][A-Za-z_0-9]*)
  | (?P<op>==|!=|<=|>=|[-+*/%<>=()\[\],:])
  | (?P<ws>[ ]+)
""", re.VERBOSE)
KEYWORDS = {"def", "end", "while", "if", "elif", "else", "halt", "local", "global", "and", "or",
            "not", "True", "False"}


def tokenize(s: str, line: int) -> list[tuple[str, str]]:
    out = []
    pos = 0
    while pos < len(s):
        m = _TOKEN.match(s, pos)
        if not m:
            raise ReadError(f"line {line}: unexpected text {s[pos:pos + 20]!r}")
        kind = m.lastgroup
        if kind != "ws":
            out.append((kind, m.group()))
        pos = m.end()
    return out


class _Expr:
    """Recursive-descent expression parser over one line's tokens."""

    def __init__(self, toks: list[tuple[str, str]], line: int) -> None:
        self.t = toks
        self.i = 0
        self.line = line

    def peek(self) -> tuple[str, str] | None:
        return self.t[self.i] if self.i < len(self.t) else None

    def take(self, value: str | None = None, kind: str | None = None) -> tuple[str, str]:
        tok = self.peek()
        if tok is None or (value is not None and tok[1] != value) or (
                kind is not None and tok[0] != kind):
            raise ReadError(f"line {self.line}: expected {value or kind}, got {tok}")
        self.i += 1
        return tok

    def at(self, value: str) -> bool:
        tok = self.peek()
        return tok is not None and tok[1] == value and tok[0] in ("op", "name")

    def done(self) -> bool:
        return self.i == len(self.t)

    def expr(self) -> Any:
        left = self.and_()
        while self.at("or"):
            self.take()
            left = BinOp("or", left, self.and_())
        return left

    def and_(self) -> Any:
        left = self.not_()
        while self.at("and"):
            self.take()
            left = BinOp("and", left, self.not_())
        return left

    def not_(self) -> Any:
        if self.at("not"):
            self.take()
            return Unary("not", self.not_())
        return self.cmp()

    def cmp(self) -> Any:
        left = self.add()
        tok = self.peek()
        if tok and tok[0] == "op" and tok[1] in ("==", "!=", "<", "<=", ">", ">="):
            self.take()
            left = BinOp(tok[1], left, self.add())
            nxt = self.peek()
            if nxt and nxt[0] == "op" and nxt[1] in ("==", "!=", "<", "<=", ">", ">="):
                raise ReadError(f"line {self.line}: chained comparison")
        return left

    def add(self) -> Any:
        left = self.mul()
        while (tok := self.peek()) and tok[0] == "op" and tok[1] in "+-" and len(tok[1]) == 1:
            self.take()
            left = BinOp(tok[1], left, self.mul())
        return left

    def mul(self) -> Any:
        left = self.unary()
        while (tok := self.peek()) and tok[0] == "op" and tok[1] in ("*", "/", "%"):
            self.take()
            left = BinOp(tok[1], left, self.unary())
        return left

    def unary(self) -> Any:
        if self.at("-"):
            self.take()
            return Unary("-", self.unary())
        return self.postfix()

    def postfix(self) -> Any:
        node = self.atom()
        while self.at("["):
            self.take("[")
            idx = self.expr()
            self.take("]")
            node = Index(node, idx)
        return node

    def atom(self) -> Any:
        tok = self.peek()
        if tok is None:
            raise ReadError(f"line {self.line}: expression expected")
        kind, val = tok
        if kind == "num":
            self.take()
            return Num(float(val) if "." in val else int(val))
        if kind == "str":
            self.take()
            return Str(val[1:-1])
        if kind == "name":
            self.take()
            if val in ("True", "False"):
                return Bool(val == "True")
            if val in KEYWORDS:
                raise ReadError(f"line {self.line}: keyword {val!r} in an expression")
            if self.at("("):
                return self.call(val)
            return Name(val)
        if val == "[":
            self.take()
            items = []
            if not self.at("]"):
                items.append(self.expr())
                while self.at(","):
                    self.take()
                    items.append(self.expr())
            self.take("]")
            return ListLit(items)
        if val == "(":
            self.take()
            e = self.expr()
            self.take(")")
            return e
        raise ReadError(f"line {self.line}: unexpected {val!r}")

    def call(self, name: str) -> Call:
        self.take("(")
        args: list = []
        kwargs: list = []
        if not self.at(")"):
            while True:
                tok, nxt = self.peek(), self.t[self.i + 1] if self.i + 1 < len(self.t) else None
                if tok and tok[0] == "name" and nxt and nxt == ("op", "="):
                    self.i += 2
                    kwargs.append((tok[1], self.expr()))
                else:
                    if kwargs:
                        raise ReadError(f"line {self.line}: positional after keyword argument")
                    args.append(self.expr())
                if not self.at(","):
                    break
                self.take(",")
        self.take(")")
        return Call(name, args, kwargs, self.line)


def _full_expr(toks: list, line: int) -> Any:
    p = _Expr(toks, line)
    e = p.expr()
    if not p.done():
        raise ReadError(f"line {line}: trailing tokens {p.t[p.i:]}")
    return e


# ---------------------------------------------------------------- parser
def parse(text: str) -> Program:
    """Parse a whole program; raise ReadError on any rule or subset violation."""
    if not text.isascii():
        raise ReadError("non-ASCII character")
    if "\r" in text or "\t" in text:
        raise ReadError("CR or tab in program")
    if not text.endswith("\n"):
        raise ReadError("program does not end with a newline")
    lines = text[:-1].split("\n")
    if not lines[0].startswith("def ") or lines[-1] != "end":
        raise ReadError("first line must be 'def ...' and last line 'end', in column 0")
    comments: list[str] = []
    # stack of (kind, node, body list); kind in def/while/if
    root: list = []
    stack: list[tuple[str, Any, list]] = []
    for no, raw in enumerate(lines, start=1):
        if raw.strip() == "":
            raise ReadError(f"line {no}: blank line")
        indent = len(raw) - len(raw.lstrip(" "))
        s = raw[indent:]
        if no not in (1, len(lines)) and indent == 0:
            raise ReadError(f"line {no}: not indented")
        if s.startswith("#"):
            if not stack or indent != 2 * len(stack):
                raise ReadError(f"line {no}: comment outside the program or misindented")
            comments.append(s[1:].strip())
            continue
        toks = tokenize(s, no)
        head = toks[0][1] if toks[0][0] == "name" else None
        closing = head in ("end", "elif", "else")
        want = 2 * (len(stack) - (1 if closing else 0))
        if indent != want:
            raise ReadError(f"line {no}: indent {indent}, expected {want}")
        body = stack[-1][2] if stack else root
        if head == "def":
            p = _Expr(toks[1:], no)
            name = p.take(kind="name")[1]
            p.take("(")
            params: list[str] = []
            if not p.at(")"):
                params.append(p.take(kind="name")[1])
                while p.at(","):
                    p.take(",")
                    params.append(p.take(kind="name")[1])
            p.take(")")
            p.take(":")
            if not p.done() or name in KEYWORDS:
                raise ReadError(f"line {no}: bad def")
            if stack and stack[-1][0] != "def":
                raise ReadError(f"line {no}: def inside a block")
            node = FuncDef(name, params, [], no)
            body.append(node)
            stack.append(("def", node, node.body))
        elif head in ("while", "if"):
            if toks[-1] != ("op", ":"):
                raise ReadError(f"line {no}: missing ':'")
            cond = _full_expr(toks[1:-1], no)
            if head == "while":
                node = While(cond, [], no)
                body.append(node)
                stack.append(("while", node, node.body))
            else:
                node = If([(cond, [])], no)
                body.append(node)
                stack.append(("if", node, node.branches[0][1]))
        elif head in ("elif", "else"):
            if not stack or stack[-1][0] != "if" or stack[-1][1].branches[-1][0] is None:
                raise ReadError(f"line {no}: {head} without if")
            if toks[-1] != ("op", ":"):
                raise ReadError(f"line {no}: missing ':'")
            cond = _full_expr(toks[1:-1], no) if head == "elif" else None
            if head == "else" and len(toks) != 2:
                raise ReadError(f"line {no}: bad else")
            node = stack[-1][1]
            node.branches.append((cond, []))
            stack[-1] = ("if", node, node.branches[-1][1])
        elif head == "end":
            if len(toks) != 1 or not stack:
                raise ReadError(f"line {no}: unbalanced end")
            stack.pop()
            if not stack and no != len(lines):
                raise ReadError(f"line {no}: text after the program's end")
        elif head == "halt":
            if len(toks) != 1:
                raise ReadError(f"line {no}: bad halt")
            body.append(HaltStmt(no))
        else:
            scope = None
            rest = toks
            if head in ("local", "global"):
                scope, rest = head, toks[1:]
            if len(rest) >= 2 and rest[0][0] == "name" and rest[1] == ("op", "="):
                if rest[0][1] in KEYWORDS:
                    raise ReadError(f"line {no}: assignment to keyword")
                body.append(Assign(scope, rest[0][1], _full_expr(rest[2:], no), no))
            elif scope is None:
                e = _full_expr(toks, no)
                if not isinstance(e, Call):
                    raise ReadError(f"line {no}: unknown statement {s[:40]!r}")
                body.append(ExprStmt(e, no))
            else:
                raise ReadError(f"line {no}: bad {scope} declaration")
        if not stack and no != len(lines):
            raise ReadError(f"line {no}: statement outside the program")
    if stack:
        raise ReadError("unbalanced blocks at end of file")
    if len(root) != 1 or not isinstance(root[0], FuncDef) or root[0].params:
        raise ReadError("the file must hold exactly one parameterless def")
    return Program(root[0], comments)


# ---------------------------------------------------------------- catalogue
def load_catalogue(folder: Path) -> dict[str, list[dict]]:
    """name -> parameter list, from the VS Code extension's *Functions.json files."""
    cat: dict[str, list[dict]] = {}
    for f in sorted(folder.glob("*.json")):
        for d in json.loads(f.read_text(encoding="utf-8")):
            cat[d["Name"]] = d["Parameters"]
    return cat


def _walk(node: Any):
    """Every AST node below (and including) ``node``."""
    if isinstance(node, (list, tuple)):
        for n in node:
            yield from _walk(n)
        return
    if not hasattr(node, "__dict__"):
        return
    yield node
    for v in vars(node).values():
        yield from _walk(v)


def check_calls(program: Program, catalogue: dict[str, list[dict]]) -> list[str]:
    """Every call names a built-in (or a function defined in the program) with an acceptable
    argument count (required = parameters without a Default) and known keyword names.
    Returns the names called; raises ReadError otherwise."""
    defined = {n.name: n for n in _walk(program.main.body) if isinstance(n, FuncDef)}
    called = []
    for n in _walk(program.main):
        if not isinstance(n, Call):
            continue
        called.append(n.name)
        if n.name in defined:
            if n.kwargs or len(n.args) != len(defined[n.name].params):
                raise ReadError(f"line {n.line}: {n.name} called with wrong arguments")
            continue
        if n.name not in catalogue:
            raise ReadError(f"line {n.line}: {n.name} is not a URScript built-in")
        params = catalogue[n.name]
        labels = [p["Label"] for p in params]
        required = sum(1 for p in params if p.get("Default", "") == "")
        npos = len(n.args)
        if npos > len(params):
            raise ReadError(f"line {n.line}: {n.name} takes at most {len(params)} arguments")
        given = set(labels[:npos])
        for k, _ in n.kwargs:
            if k not in labels or k in given:
                raise ReadError(f"line {n.line}: {n.name} has no (free) parameter {k!r}")
            given.add(k)
        missing = [lab for lab, p in zip(labels, params, strict=True)
                   if p.get("Default", "") == "" and lab not in given]
        if missing or len(given) < required:
            raise ReadError(f"line {n.line}: {n.name} misses {missing}")
    return called


# ---------------------------------------------------------------- interpreter
class Machine:
    """Run a parsed program with recorded built-ins.

    ``servoj``/``movej``/``stopj``/``popup`` calls are appended to ``self.log`` as
    (name, args, kwargs). ``actual_q`` is what get_actual_joint_positions returns (default:
    the last movej target). ``on_servoj``/``on_sync``/``on_input`` (optional) are called at
    each servoj, sync and read_input_integer_register, e.g. to play the streamer side of the
    rtde layout; ``inputs_int``/``inputs_float``/``outputs_int`` are the RTDE registers.
    """

    def __init__(self, program: Program, *, steptime: float = 0.002,
                 max_steps: int = 50_000_000) -> None:
        self.program = program
        self.steptime = steptime
        self.log: list[tuple[str, list, dict]] = []
        self.actual_q: list[float] | None = None
        self.inputs_int: dict[int, int] = {}
        self.inputs_float: dict[int, float] = {}
        self.outputs_int: dict[int, int] = {}
        self.on_servoj: Callable[[Machine], None] | None = None
        self.on_sync: Callable[[Machine], None] | None = None
        self.on_input: Callable[[Machine], None] | None = None
        self.halted = False
        self.budget = max_steps
        self.funcs: dict[str, FuncDef] = {}
        self.globals: dict[str, Any] = {}

    # built-ins ---------------------------------------------------------
    def _builtin(self, name: str, args: list, kwargs: dict) -> Any:
        if name in ("servoj", "movej", "stopj", "popup", "textmsg"):
            self.log.append((name, args, kwargs))
            if name == "movej":
                self.actual_q = list(args[0])
            if name == "servoj":
                q = args[0]
                if len(q) != 6 or not all(isinstance(v, (int, float)) and math.isfinite(v)
                                          for v in q):
                    raise ReadError(f"servoj target {q!r} is not 6 finite numbers")
                if self.on_servoj:
                    self.on_servoj(self)
            return None
        if name == "get_actual_joint_positions":
            if self.actual_q is None:
                raise ReadError("get_actual_joint_positions before any movej (test setup)")
            return list(self.actual_q)
        if name == "norm":
            a = args[0]
            return math.sqrt(sum(v * v for v in a)) if isinstance(a, list) else abs(a)
        if name == "get_steptime":
            return self.steptime
        if name == "read_input_integer_register":
            if self.on_input:
                self.on_input(self)
            return self.inputs_int.get(args[0], 0)
        if name == "read_input_float_register":
            return self.inputs_float.get(args[0], 0.0)
        if name == "write_output_integer_register":
            self.outputs_int[args[0]] = args[1]
            return None
        if name == "sync":
            if self.on_sync:
                self.on_sync(self)
            return None
        raise ReadError(f"interpreter has no model of built-in {name}")

    # evaluation --------------------------------------------------------
    def run(self) -> Machine:
        try:
            self._call(self.program.main, [], {})
        except Halt:
            self.halted = True
        return self

    def _call(self, f: FuncDef, args: list, kwargs: dict) -> Any:
        env = dict(zip(f.params, args, strict=True))
        for node in f.body:
            if isinstance(node, FuncDef):
                self.funcs[node.name] = node
        self._block([n for n in f.body if not isinstance(n, FuncDef)], env)
        return None

    def _block(self, body: list, env: dict) -> None:
        for st in body:
            self.budget -= 1
            if self.budget < 0:
                raise ReadError("step budget exhausted (endless loop?)")
            if isinstance(st, Assign):
                v = self._eval(st.value, env)
                if st.scope == "global":
                    self.globals[st.name] = v
                elif st.name in self.globals and st.name not in env and st.scope is None:
                    self.globals[st.name] = v
                else:
                    env[st.name] = v
            elif isinstance(st, ExprStmt):
                self._eval(st.call, env)
            elif isinstance(st, HaltStmt):
                raise Halt()
            elif isinstance(st, While):
                while self._truth(self._eval(st.cond, env)):
                    self._block(st.body, env)
                    self.budget -= 1
                    if self.budget < 0:
                        raise ReadError("step budget exhausted (endless loop?)")
            elif isinstance(st, If):
                for cond, b in st.branches:
                    if cond is None or self._truth(self._eval(cond, env)):
                        self._block(b, env)
                        break
            else:
                raise ReadError(f"cannot execute {st!r}")

    @staticmethod
    def _truth(v: Any) -> bool:
        if not isinstance(v, bool):
            raise ReadError(f"condition is {v!r}, not a bool")
        return v

    def _eval(self, e: Any, env: dict) -> Any:
        if isinstance(e, (Num, Str, Bool)):
            return e.value
        if isinstance(e, Name):
            if e.id in env:
                return env[e.id]
            if e.id in self.globals:
                return self.globals[e.id]
            raise ReadError(f"name {e.id!r} is not defined in this scope")
        if isinstance(e, ListLit):
            return [self._eval(i, env) for i in e.items]
        if isinstance(e, Index):
            target = self._eval(e.target, env)
            idx = self._eval(e.index, env)
            if not isinstance(idx, int) or not isinstance(target, list):
                raise ReadError(f"bad index {idx!r}")
            if not 0 <= idx < len(target):
                raise ReadError(f"index {idx} out of range {len(target)}")
            return target[idx]
        if isinstance(e, Unary):
            v = self._eval(e.operand, env)
            return (not self._truth(v)) if e.op == "not" else -v
        if isinstance(e, BinOp):
            if e.op == "and":
                return self._truth(self._eval(e.left, env)) and self._truth(
                    self._eval(e.right, env))
            if e.op == "or":
                return self._truth(self._eval(e.left, env)) or self._truth(
                    self._eval(e.right, env))
            a, b = self._eval(e.left, env), self._eval(e.right, env)
            for v in (a, b):
                if not isinstance(v, (int, float)) or isinstance(v, bool):
                    raise ReadError(f"arithmetic on {v!r}")
            ops = {"+": lambda: a + b, "-": lambda: a - b, "*": lambda: a * b,
                   "/": lambda: a / b, "%": lambda: a % b, "==": lambda: a == b,
                   "!=": lambda: a != b, "<": lambda: a < b, "<=": lambda: a <= b,
                   ">": lambda: a > b, ">=": lambda: a >= b}
            return ops[e.op]()
        if isinstance(e, Call):
            args = [self._eval(a, env) for a in e.args]
            kwargs = {k: self._eval(v, env) for k, v in e.kwargs}
            if e.name in self.funcs:
                return self._call(self.funcs[e.name], args, kwargs)
            return self._builtin(e.name, args, kwargs)
        raise ReadError(f"cannot evaluate {e!r}")
