"""A small expression language over splat attributes, for ``--keep 'opacity > 0.05'`` and friends.

Grammar (keywords are case-insensitive; whitespace is free)::

    expression := or
    or         := and ("or" and)*
    and        := not ("and" not)*
    not        := "not" not | "(" or ")" | comparison | NAME
    comparison := operand (CMP operand)+        CMP: <  <=  >  >=  ==  !=
    operand    := NAME | ["-"] NUMBER            NUMBER: 12, 0.5, .5, 1e-3, inf

Names are the attributes of :mod:`splatfield.edit.attributes` (``opacity``, ``scale_max``, ``x``, raw fields
such as ``opacity_raw``, extras columns ...). A chain ``0.1 < opacity <= 0.5`` means ``0.1 < opacity and
opacity <= 0.5``; each comparison needs at least one name. A bare NAME must be a bool extras column.
Comparisons with NaN are false (so ``not (opacity > 0)`` holds for a NaN opacity).

The text is read by a hand-written tokenizer and recursive-descent parser (no ``eval``). Errors are one-line
``ValueError``s that quote the expression and name the offending token and its column.
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from ..splats import Splats
from .attributes import attribute

_TOKEN = re.compile(r"""
    (?P<space>\s+)
  | (?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<name>[A-Za-z_][A-Za-z_0-9]*)
  | (?P<op><=|>=|==|!=|<|>)
  | (?P<punct>[()\-])
""", re.VERBOSE)
_KEYWORDS = ("and", "or", "not")
_COMPARE: dict[str, Callable[[Tensor, Tensor], Tensor]] = {
    "<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge, "==": operator.eq, "!=": operator.ne,
}


@dataclass(frozen=True)
class _Token:
    kind: str  # number, name, keyword, op, punct, end
    text: str
    column: int  # 1-based


def _tokenize(text: str) -> list[_Token]:
    tokens, pos = [], 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:
            bad = text[pos]
            hint = " (equality is '==')" if bad == "=" else " (use 'and', 'or', 'not')" if bad in "&|!~" else ""
            raise ValueError(f"bad expression {text!r}: unexpected character {bad!r} at column {pos + 1}{hint}")
        kind = m.lastgroup
        if kind == "name" and m.group().lower() in _KEYWORDS:
            tokens.append(_Token("keyword", m.group().lower(), pos + 1))
        elif kind == "name" and m.group().lower() == "inf":
            tokens.append(_Token("number", "inf", pos + 1))
        elif kind != "space":
            tokens.append(_Token(kind, m.group(), pos + 1))
        pos = m.end()
    tokens.append(_Token("end", "", len(text) + 1))
    return tokens


# ---------------------------------------------------------------- syntax tree
@dataclass(frozen=True)
class _Name:
    name: str
    column: int


@dataclass(frozen=True)
class _Number:
    value: float


@dataclass(frozen=True)
class _Compare:
    operands: tuple[_Name | _Number, ...]
    ops: tuple[str, ...]


@dataclass(frozen=True)
class _Flag:
    name: _Name


@dataclass(frozen=True)
class _Not:
    operand: _Node


@dataclass(frozen=True)
class _BoolOp:
    op: str  # "and" | "or"
    operands: tuple[_Node, ...]


_Node = _Compare | _Flag | _Not | _BoolOp


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens = _tokenize(text)
        self.i = 0

    def peek(self) -> _Token:
        return self.tokens[self.i]

    def at(self, kind: str, text: str) -> bool:
        tok = self.tokens[self.i]
        return tok.kind == kind and tok.text == text

    def take(self) -> _Token:
        tok = self.tokens[self.i]
        self.i += 1
        return tok

    def fail(self, tok: _Token, expected: str) -> ValueError:
        what = "end of expression" if tok.kind == "end" else repr(tok.text)
        return ValueError(f"bad expression {self.text!r}: unexpected {what} at column {tok.column} "
                          f"(expected {expected})")

    def parse(self) -> _Node:
        if self.peek().kind == "end":
            raise ValueError("bad expression '': it is empty")
        node = self.or_()
        if self.peek().kind != "end":
            raise self.fail(self.peek(), "'and', 'or' or the end")
        return node

    def or_(self) -> _Node:
        parts = [self.and_()]
        while self.at("keyword", "or"):
            self.take()
            parts.append(self.and_())
        return parts[0] if len(parts) == 1 else _BoolOp("or", tuple(parts))

    def and_(self) -> _Node:
        parts = [self.not_()]
        while self.at("keyword", "and"):
            self.take()
            parts.append(self.not_())
        return parts[0] if len(parts) == 1 else _BoolOp("and", tuple(parts))

    def not_(self) -> _Node:
        tok = self.peek()
        if self.at("keyword", "not"):
            self.take()
            return _Not(self.not_())
        if self.at("punct", "("):
            self.take()
            node = self.or_()
            close = self.take()
            if close.kind != "punct" or close.text != ")":
                raise self.fail(close, "')'")
            return node
        first = self.operand()
        if self.peek().kind != "op":
            if isinstance(first, _Name) and (self.peek().kind in ("end", "keyword") or self.at("punct", ")")):
                return _Flag(first)
            raise self.fail(self.peek(), "a comparison operator (<, <=, >, >=, ==, !=)")
        operands, ops = [first], []
        while self.peek().kind == "op":
            ops.append(self.take().text)
            operands.append(self.operand())
        if not any(isinstance(o, _Name) for o in operands):
            raise ValueError(f"bad expression {self.text!r}: the comparison at column {tok.column} compares no "
                             "attribute")
        return _Compare(tuple(operands), tuple(ops))

    def operand(self) -> _Name | _Number:
        tok = self.take()
        if tok.kind == "name":
            return _Name(tok.text, tok.column)
        sign = 1.0
        if tok.kind == "punct" and tok.text == "-":
            sign, tok = -1.0, self.take()
            if tok.kind != "number":
                raise self.fail(tok, "a number after '-'")
        if tok.kind == "number":
            return _Number(sign * (math.inf if tok.text == "inf" else float(tok.text)))
        raise self.fail(tok, "an attribute name, a number, 'not' or '('")


# ---------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class Expression:
    """A parsed expression; :meth:`evaluate` gives its (N,) bool selection of a scene."""

    text: str
    _tree: _Node

    @property
    def names(self) -> list[str]:
        """The attribute names the expression reads, in order of appearance, each once."""
        found: list[str] = []

        def walk(node: _Node) -> None:
            if isinstance(node, _Compare):
                found.extend(o.name for o in node.operands if isinstance(o, _Name))
            elif isinstance(node, _Flag):
                found.append(node.name.name)
            elif isinstance(node, _Not):
                walk(node.operand)
            else:
                for part in node.operands:
                    walk(part)

        walk(self._tree)
        return list(dict.fromkeys(found))

    def evaluate(self, splats: Splats) -> Tensor:
        """(N,) bool: the splats for which the expression holds.

        Raises:
            ValueError: a name that is no attribute of ``splats`` (or a bare name that is no bool column),
                naming it and its column.
        """
        cache: dict[str, Tensor] = {}

        def value(node: _Name | _Number) -> Tensor | float:
            if isinstance(node, _Number):
                return node.value
            if node.name not in cache:
                try:
                    cache[node.name] = attribute(splats, node.name)
                except ValueError as e:
                    raise ValueError(f"in expression {self.text!r} at column {node.column}: {e}") from None
            return cache[node.name]

        def run(node: _Node) -> Tensor:
            if isinstance(node, _Compare):
                out = torch.ones(len(splats), dtype=torch.bool, device=splats.device)
                for a, op, b in zip(node.operands[:-1], node.ops, node.operands[1:], strict=True):
                    out &= torch.as_tensor(_COMPARE[op](value(a), value(b)), device=splats.device)
                return out
            if isinstance(node, _Flag):
                col = value(node.name)
                if not isinstance(col, Tensor) or col.dtype != torch.bool:
                    raise ValueError(f"in expression {self.text!r} at column {node.name.column}: {node.name.name!r} "
                                     f"is not a bool column; compare it, e.g. '{node.name.name} > 0'")
                return col
            if isinstance(node, _Not):
                return ~run(node.operand)
            parts = [run(p) for p in node.operands]
            out = parts[0].clone()
            for p in parts[1:]:
                out = (out & p) if node.op == "and" else (out | p)
            return out

        return run(self._tree)


def parse_expression(text: str) -> Expression:
    """Parse ``text`` (see the module's grammar); syntax errors raise a one-line ValueError."""
    if not isinstance(text, str):
        raise ValueError(f"an expression must be a string, got {type(text).__name__}")
    return Expression(text, _Parser(text).parse())


def select(splats: Splats, expression: str | Expression) -> Tensor:
    """(N,) bool selection of ``splats`` by an expression such as ``"opacity > 0.05 and scale_max < 0.5"``."""
    expr = parse_expression(expression) if isinstance(expression, str) else expression
    return expr.evaluate(splats)
