"""Reading a program: the lark grammar (``al.lark``), the syntax tree, and syntax errors.

The parser is LALR(1) with lark's contextual lexer, so a unit (``m``, ``s``, ``N``) is only a
unit right after a number and stays free as a name elsewhere. Its tree is turned into the small
frozen dataclasses below (the AST the compiler checks and translates), each with the 1-based
``(line, column)`` of its first token, and expressions with their source text, so that every
error can quote and point at what the programmer wrote. Syntax errors become ``CompileError``
with a reason in the language's words (``expected ';' after ')'``), not lark's terminal names.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

from lark import Lark, Token, Transformer, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken
from lark.lexer import PatternStr

from hal_hil.language.tree import (
    Affix,
    Assign,
    Bin,
    Block,
    Call,
    Cobegin,
    Deproach,
    EventDecl,
    EventStmt,
    GroupDecl,
    HandStmt,
    Ident,
    If,
    MonitorDecl,
    Move,
    Name,
    Num,
    OnClause,
    Pause,
    Point,
    Pos,
    Print,
    Program,
    ScalarDecl,
    Stop,
    Str,
    Straight,
    Switch,
    Unary,
    ValueDecl,
    While,
    WithDuration,
)

KEYWORDS = frozenset((
    "MOVE", "TO", "VIA", "WHERE", "DURATION", "THEN", "WITH", "ON", "DO", "MONITOR", "EVERY",
    "ENABLE", "DISABLE", "GROUP", "EVENT", "SCALAR", "SIGNAL", "WAIT", "STOP", "PAUSE", "IF",
    "ELSE", "WHILE", "PRINT", "BEGIN", "END", "COBEGIN", "COEND", "AND", "OR", "NOT", "COMMENT",
    "FRAME", "VECTOR", "ROT", "APPROACH", "DEPARTURE", "OPEN", "CLOSE", "CENTER", "FORCE",
    "AFFIX", "UNFIX", "STRAIGHT"))
UNIT_LIST = "deg, rad, mm, cm, m, ms, s, sec, N*m, Nm, N"  # the spellings the UNIT token takes


class CompileError(ValueError):
    """A program the compiler refuses; ``str()`` is ``file:line:column: reason``."""

    def __init__(self, source: str, line: int, column: int, reason: str) -> None:
        super().__init__(f"{source}:{line}:{column}: {reason}")
        self.source, self.line, self.column, self.reason = source, line, column, reason


# ---- tree -> AST -------------------------------------------------------------------------

def _pos(x: Token | object) -> Pos:
    return (x.line, x.column)  # type: ignore[attr-defined]


def _drop(children: list) -> list:
    """Children without keyword and '(' tokens (they carry no meaning past their position)."""
    return [c for c in children
            if not (isinstance(c, Token) and (c.type in KEYWORDS or c.type == "LPAR"))]


def _ident(tok: Token) -> Ident:
    return Ident(str(tok), _pos(tok))


@v_args(meta=True)
class _ToAst(Transformer):
    """The lark tree, bottom up, into the dataclasses above."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.text = text

    def _src(self, meta) -> str:
        return self.text[meta.start_pos:meta.end_pos]

    # expressions
    def number(self, meta, ch):
        return Num(_pos(meta), self._src(meta), float(ch[0]), str(ch[1]) if len(ch) > 1 else None)

    def string(self, meta, ch):
        return Str(_pos(meta), self._src(meta), str(ch[0])[1:-1].replace('""', '"'))

    def name(self, meta, ch):
        return Name(_pos(meta), self._src(meta), str(ch[0]))

    def call(self, meta, ch):
        unit = str(ch[-1]) if isinstance(ch[-1], Token) and ch[-1].type == "UNIT" else None
        args = _drop(ch[1:-1] if unit else ch[1:])
        return Call(_pos(meta), self._src(meta), str(ch[0]), tuple(args), unit)

    def binop(self, meta, ch):
        left, op, right = ch
        return Bin(_pos(meta), self._src(meta), str(op).upper(), left, right, _pos(op))

    def unary(self, meta, ch):
        return Unary(_pos(meta), self._src(meta), str(ch[0]).upper(), ch[1])

    # declarations
    def group_decl(self, meta, ch):
        names = [_ident(t) for t in _drop(ch)]
        return GroupDecl(_pos(meta), names[0], tuple(names[1:]))

    def event_decl(self, meta, ch):
        return EventDecl(_pos(meta), tuple(_ident(t) for t in _drop(ch)))

    def scalar_item(self, meta, ch):
        return (_ident(ch[0]), ch[1] if len(ch) > 1 else None)

    def scalar_decl(self, meta, ch):
        return ScalarDecl(_pos(meta), tuple(_drop(ch)))

    def value_decl(self, meta, ch):
        return ValueDecl(_pos(meta), str(ch[0]).lower(), tuple(_drop(ch)))

    def every(self, meta, ch):
        return ("every", ch[1])

    def on_clause(self, meta, ch):
        rest = _drop(ch)
        every = next((c[1] for c in rest if isinstance(c, tuple)), None)
        return OnClause(rest[0], every, rest[-1], _pos(meta))

    def monitor_decl(self, meta, ch):
        name, on = _drop(ch)
        return MonitorDecl(_pos(meta), _ident(name), on)

    def enable(self, meta, ch):
        return Switch(_pos(meta), _ident(ch[1]), True)

    def disable(self, meta, ch):
        return Switch(_pos(meta), _ident(ch[1]), False)

    # motions
    def frame_name(self, meta, ch):
        return ((Name(_pos(meta), self._src(meta), str(ch[0])),), _pos(meta))

    def frame_goal(self, meta, ch):
        return ((ch[0],), _pos(meta))

    def goal(self, meta, ch):
        return (tuple(_drop(ch)), _pos(ch[0]))

    def where(self, meta, ch):
        return ("where", ch[-1])

    def then(self, meta, ch):
        return ("then", ch[-1])

    def point(self, meta, ch):
        (coords, pos), parts = ch[0], dict(ch[1:])
        return Point(coords, parts.get("where"), parts.get("then"), pos)

    def via(self, meta, ch):
        return ch[1]

    def with_approach(self, meta, ch):
        return self._deproach(meta, ch, True)

    def with_departure(self, meta, ch):
        return self._deproach(meta, ch, False)

    def _deproach(self, meta, ch, approach: bool) -> Deproach:
        rest = _drop(ch)
        where = rest[1][1] if len(rest) > 1 else None
        return Deproach(approach, rest[0], where, _pos(meta))

    def with_straight(self, meta, ch):
        return Straight(_drop(ch)[0], _pos(meta))

    def with_duration(self, meta, ch):
        return WithDuration(ch[-1], _pos(meta))

    def move(self, meta, ch):
        rest = _drop(ch)
        return Move(_pos(meta), _ident(rest[0]), rest[1], tuple(rest[2:]))

    # other statements
    def hand(self, meta, ch):
        action, name = str(ch[0]).upper(), _ident(ch[1])
        width = force = None
        for i, c in enumerate(ch):
            if isinstance(c, Token) and c.type == "TO":
                width = ch[i + 1]
            elif isinstance(c, Token) and c.type == "FORCE":
                force = ch[i + 1]
        return HandStmt(_pos(meta), action, name, width, force)

    def affix(self, meta, ch):
        return Affix(_pos(meta), _ident(ch[1]), _ident(ch[3]))

    def unfix(self, meta, ch):
        return Affix(_pos(meta), _ident(ch[1]), None)

    def signal(self, meta, ch):
        return EventStmt(_pos(meta), _ident(ch[1]), True)

    def wait(self, meta, ch):
        return EventStmt(_pos(meta), _ident(ch[1]), False)

    def stop(self, meta, ch):
        return Stop(_pos(meta), _ident(ch[1]) if len(ch) > 1 else None)

    def pause(self, meta, ch):
        return Pause(_pos(meta), ch[1])

    def assign(self, meta, ch):
        return Assign(_pos(meta), _ident(ch[0]), ch[1])

    def if_stmt(self, meta, ch):
        rest = _drop(ch)
        return If(_pos(meta), rest[0], rest[1], rest[2] if len(rest) > 2 else None)

    def while_stmt(self, meta, ch):
        cond, body = _drop(ch)
        return While(_pos(meta), cond, body)

    def print(self, meta, ch):
        return Print(_pos(meta), tuple(ch[1:]))

    def block(self, meta, ch):
        return Block(_pos(meta), tuple(_drop(ch)), _pos(ch[-1]))

    def cobegin(self, meta, ch):
        return Cobegin(_pos(meta), tuple(_drop(ch)), _pos(ch[-1]))

    def start(self, meta, ch):
        end = (meta.end_line, meta.end_column - 1) if ch else (1, 1)
        return Program(tuple(ch), end)


# ---- parsing and syntax errors -----------------------------------------------------------

@cache
def parser() -> Lark:
    grammar = (Path(__file__).with_name("al.lark")).read_text()
    return Lark(grammar, parser="lalr", lexer="contextual", propagate_positions=True)


_SHOWN = {"NAME": "a name", "NUMBER": "a number", "UNIT": "a unit", "STRING": "a string",
          "COMP_OP": "a comparison", "$END": "end of program"}


def _expected(name: str) -> str:
    if name in _SHOWN:
        return _SHOWN[name]
    if name in KEYWORDS:
        return name
    pattern = parser().get_terminal(name).pattern
    return f"'{pattern.value}'" if isinstance(pattern, PatternStr) else name


def _got(tok: Token) -> str:
    if tok.type == "$END":
        return "end of program"
    text = str(tok)
    return f"'{text if len(text) <= 20 else text[:17] + '...'}'"


def _choices(names: set[str]) -> str:
    shown = sorted({_expected(n) for n in names})
    return shown[0] if len(shown) == 1 else f"{', '.join(shown[:-1])} or {shown[-1]}"


def _accepted(exc: UnexpectedToken) -> set[str]:
    """The terminals the parser would have taken. (An error the contextual lexer raises lists
    only what that state's lexer could match, where a keyword hides inside NAME.)"""
    state = exc.state
    if state is not None and hasattr(state, "parse_conf"):
        return {t for t in state.parse_conf.states[state.position] if t.isupper()}
    return set(exc.expected)


def _reason(exc: UnexpectedToken, before: list[Token], text: str) -> str:
    tok, expected, got = exc.token, _accepted(exc), _got(exc.token)
    prev = before[-1] if before else None
    if prev is not None and prev.type == "NUMBER" and tok.type == "NAME" and "UNIT" in expected:
        return f"unknown unit '{tok}' (the units are {UNIT_LIST})"
    if "SEMICOLON" in expected and prev is not None:
        if prev.type == "UNIT" and len(before) > 1:  # quote the quantity: '1 s', not 's'
            return f"expected ';' after '{text[before[-2].start_pos:prev.end_pos]}', got {got}"
        return f"expected ';' after {_got(prev)}, got {got}"
    for closer in ("END", "COEND"):
        if closer in expected and tok.type == "$END":
            return f"unexpected end of program, expected {closer}"
    if "MOVE" in expected:
        return f"expected a statement, got {got}"
    if "NUMBER" in expected:
        return f"expected an expression, got {got}"
    if len({_expected(n) for n in expected}) <= 4:
        return f"unexpected {got}, expected {_choices(expected)}"
    return f"unexpected {got}"


def _syntax_error(exc: UnexpectedInput, before: list[Token], text: str,
                  source: str) -> CompileError:
    if isinstance(exc, UnexpectedCharacters):
        char = exc.char
        reason = "unterminated string" if char == '"' else f"unexpected character {char!r}"
        return CompileError(source, exc.line, exc.column, reason)
    assert isinstance(exc, UnexpectedToken)
    if exc.token.type != "$END":
        line, col = exc.token.line, exc.token.column
    elif before:  # just after the last token
        line, col = before[-1].end_line, before[-1].end_column
    else:
        line, col = 1, 1
    return CompileError(source, line, col, _reason(exc, before, text))


def parse(text: str, source: str = "<program>") -> Program:
    """The syntax tree of a program (raises ``CompileError`` on a syntax error)."""
    ip = parser().parse_interactive(text)
    seen: list[Token] = []
    try:
        for tok in ip.iter_parse():
            seen.append(tok)
        tree = ip.feed_eof(seen[-1] if seen else None)
    except UnexpectedInput as exc:
        # iter_parse yields a token before feeding it: when feeding fails, the last token
        # read is the offending one, and the tokens before it are what it came after
        if isinstance(exc, UnexpectedToken) and seen and exc.token is seen[-1]:
            seen.pop()
        raise _syntax_error(exc, seen, text, source) from None
    return _ToAst(text).transform(tree)
