"""Formulas read from strings without running them.

A basis function such as ``"x*exp(1/x)"`` is user input. ``sympy.sympify``
reads it by evaluating Python, so a string can run any code before a
whitelist sees the result. This module reads a formula over a small grammar
instead, building the sympy expression node by node; nothing in the string is
ever evaluated, imported or looked up outside the names it is given:

.. code-block:: text

    formula := sum
    sum     := product (("+" | "-") product)*
    product := unary (("*" | "/" | "%") unary)*
    unary   := ("+" | "-") unary | power
    power   := atom (("**" | "^") unary)?
    atom    := NUMBER | VARIABLE | CONSTANT | FUNCTION "(" sum ("," sum)* ")" | "(" sum ")"

This is Python's precedence (``-x**2`` is ``-(x**2)``, ``2**3**2`` is
``2**(3**2)``, ``x**-1`` is ``1/x``), with sympy's ``^`` for ``**``.
``NUMBER`` is a Python number literal (``2``, ``0.5``, ``1e-3``, ``1_000``,
``0x10``), read as sympify reads it: integers exactly, decimals as a
``sympy.Float`` of the written digits. Anything else (strings, attribute
access, subscripts, keywords, other names) raises a ``ValueError`` naming it.
"""

from __future__ import annotations

import keyword
import re
import tokenize

import sympy

# A power of exact numbers beyond this many bits is refused before sympy
# computes it: ``9**9**9`` would otherwise run for hours, and a double ends at
# 2**1024 anyway.
_MAX_EXACT_BITS = 8192

# sympy's names for numbers a law cannot evaluate, refused with what they are.
_SYMPY_NUMBERS = {"oo": "the number oo", "zoo": "the number zoo", "nan": "the number nan",
                  "I": "the symbol or constant I"}

_TOKEN = re.compile(
    r"\s*(?:"
    rf"(?P<string>{tokenize.String})"
    rf"|(?P<number>{tokenize.Number})"
    r"|(?P<name>[^\W\d]\w*)"
    r"|(?P<op>\*\*|[-+*%^(),]|/(?!/))"
    r"|(?P<other>//|==|!=|<=|>=|<<|>>|:=|->|\.\.\.|\S)"
    r")"
)

# What a refused symbol stands for in Python, so the error says why it is refused.
_CONSTRUCTS = {
    ".": "attribute access", "[": "subscripts and lists", "]": "subscripts and lists",
    "{": "sets and dictionaries", "}": "sets and dictionaries", "=": "assignments and keyword arguments",
    ":": "lambdas and slices", ":=": "assignments", ";": "statements", "@": "decorators and matrix products",
    "#": "comments", "\\": "line continuations and escapes", "`": "backquotes",
}


class _Refused(Exception):
    """The string is outside the grammar: ``detail`` says where."""


class _Unsupported(Exception):
    """The string names something the grammar has no place for: ``what`` it is."""


class _Token:
    __slots__ = ("kind", "text", "column")

    def __init__(self, kind, text, column):
        self.kind, self.text, self.column = kind, text, column

    def is_op(self, *ops):
        return self.kind == "op" and self.text in ops

    def describe(self):
        """The token as an error names it, with its column (1-based)."""
        if self.kind == "end":
            return "the end"
        where = f"at column {self.column}"
        if self.kind == "string":
            return f"the string {self.text} {where}"
        if self.kind == "name" and keyword.iskeyword(self.text):
            return f"the keyword {self.text!r} {where}"
        if self.kind == "other":
            construct = _CONSTRUCTS.get(self.text)
            suffix = f" ({construct})" if construct else ""
            return f"{self.text!r}{suffix} {where}"
        return f"{self.text!r} {where}"


def _tokens(text):
    tokens, pos = [], 0
    while True:
        match = _TOKEN.match(text, pos)
        if match is None:  # only whitespace is left
            break
        kind = match.lastgroup
        tokens.append(_Token(kind, match.group(kind), match.start(kind) + 1))
        pos = match.end()
    tokens.append(_Token("end", "", len(text) + 1))
    return tokens


def _number(token):
    text = token.text
    if text[-1] in "jJ":
        raise _Unsupported(f"the imaginary number {text}")
    if text[:2].lower() not in ("0x", "0o", "0b") and ("." in text or "e" in text.lower()):
        return sympy.Float(text)
    try:
        return sympy.Integer(int(text, 0))
    except ValueError:
        # leading zeros ("010"), or more digits than Python converts
        raise _Refused(f"the number {text[:20]}{'...' if len(text) > 20 else ''} at column "
                       f"{token.column} is not a valid integer literal of at most 4300 digits") from None


def _power(base, exponent):
    if base.is_Rational and exponent.is_Rational and base not in (0, 1, -1):
        bits = max(abs(base.p).bit_length(), base.q.bit_length())
        if abs(exponent) * bits > _MAX_EXACT_BITS:
            raise _Unsupported(f"the number {base}**{exponent} (beyond the range of a double)")
    return base**exponent


class _Parser:
    """Recursive descent over the grammar of the module docstring."""

    def __init__(self, text, names, functions, arities):
        self.tokens = _tokens(text)
        self.i = 0
        self.names = names
        self.functions = functions
        self.arities = arities
        self.unknown = set()

    def peek(self):
        return self.tokens[self.i]

    def take(self):
        token = self.tokens[self.i]
        self.i += 1
        return token

    def parse(self):
        if self.peek().kind == "end":
            raise _Refused("it is empty")
        expr = self.sum()
        token = self.peek()
        if token.kind != "end":
            raise _Refused(self._unexpected(token))
        return expr

    def _unexpected(self, token):
        if token.is_op(")"):
            if self.tokens[self.i - 1].is_op("("):
                return f"nothing stands between '(' and ')' at column {token.column}"
            return f"unmatched ')' at column {token.column}"
        if token.is_op(","):
            return f"',' at column {token.column} outside a function's arguments"
        if token.kind in ("name", "number") and not keyword.iskeyword(token.text):
            previous = self.tokens[self.i - 1].text
            return (f"{token.describe()} follows {previous!r} without an operator "
                    f"(write {previous}*{token.text} for a product)")
        return f"{token.describe()} is not allowed"

    def sum(self):
        expr = self.product()
        while self.peek().is_op("+", "-"):
            op = self.take().text
            right = self.product()
            expr = expr + right if op == "+" else expr - right
        return expr

    def product(self):
        expr = self.unary()
        while self.peek().is_op("*", "/", "%"):
            op = self.take().text
            right = self.unary()
            expr = expr * right if op == "*" else expr / right if op == "/" else expr % right
        return expr

    def unary(self):
        if self.peek().is_op("+", "-"):
            op = self.take().text
            operand = self.unary()
            return operand if op == "+" else -operand
        return self.power()

    def power(self):
        base = self.atom()
        if self.peek().is_op("**", "^"):
            self.take()
            return _power(base, self.unary())
        return base

    def atom(self):
        token = self.take()
        if token.kind == "number":
            return _number(token)
        if token.kind == "name" and not keyword.iskeyword(token.text):
            if self.peek().is_op("("):
                return self.call(token)
            if token.text in self.names:
                return self.names[token.text]
            if token.text in self.functions:
                raise _Refused(f"the function {token.text!r} at column {token.column} is not "
                               f"called (write {token.text}(x))")
            if token.text in _SYMPY_NUMBERS:
                raise _Unsupported(_SYMPY_NUMBERS[token.text])
            # Collected, so that the error lists every unknown name at once.
            self.unknown.add(token.text)
            return sympy.Symbol(token.text)
        if token.is_op("("):
            expr = self.sum()
            closing = self.take()
            if not closing.is_op(")"):
                if closing.kind == "end":
                    raise _Refused(f"'(' at column {token.column} is never closed")
                self.i -= 1
                raise _Refused(self._unexpected(closing))
            return expr
        if token.kind == "end":
            previous = self.tokens[self.i - 2].text
            raise _Refused(f"it ends after {previous!r} where a number, name or '(' is expected")
        if token.kind == "op" and not token.is_op(")", ","):
            raise _Refused(f"{token.describe()} stands where a number, name or '(' is expected")
        self.i -= 1
        raise _Refused(self._unexpected(token))

    def call(self, name):
        function = self.functions.get(name.text)
        if function is None:
            raise _Unsupported(f"the function {name.text}")
        self.take()  # "("
        args = [self.sum()]
        while self.peek().is_op(","):
            self.take()
            args.append(self.sum())
        closing = self.take()
        if not closing.is_op(")"):
            if closing.kind == "end":
                raise _Refused(f"'(' after {name.text!r} at column {name.column} is never closed")
            self.i -= 1
            raise _Refused(self._unexpected(closing))
        low, high = self.arities.get(name.text, (1, 1))
        if not low <= len(args) <= high:
            count = f"{low}" if low == high else f"{low} or {high}"
            raise _Refused(f"{name.text} at column {name.column} takes {count} argument(s), "
                           f"got {len(args)}")
        return function(*args)


def parse_formula(text, variables, functions, constants, *, owner, noun, example,
                  arities=None):
    """Read ``text`` as a formula of the grammar above, evaluating nothing.

    Parameters
    ----------
    text : str
        The formula.
    variables : dict of str to sympy.Symbol
        The variables it may use, by name.
    functions : dict of str to callable
        The functions it may call, by name: each is called with the sympy
        arguments and must return a sympy expression.
    constants : dict of str to sympy.Expr
        Named constants (``pi``, ``E``).
    owner, noun, example : str
        How the error messages name the caller, a formula and a valid one:
        ``"FunctionBasis: cannot parse function 'x*': ..."``.
    arities : dict of str to (int, int), optional
        Smallest and largest argument counts of the functions (default 1, 1).

    Returns
    -------
    sympy.Expr
        Built from sympy numbers, the given symbols and constants, ``+ - * / **
        %`` and the given functions only; sympy simplifies as it builds
        (``x + x`` is ``2*x``), exactly as ``sympify`` does.

    Raises
    ------
    ValueError
        For a string outside the grammar (naming the token and its column), a
        name that is neither a variable, a constant nor a function (listing the
        allowed ones), or a result that is not a finite real formula in the
        variables (``sqrt(-1)``, ``1/0``, ``1e400``).
    """
    names = {**constants, **variables}
    parser = _Parser(text, names, functions, arities or {})
    accepted = _accepted_text(functions, constants)
    try:
        expr = parser.parse()
        if not parser.unknown:
            check_supported(expr, variables.values(), functions, constants,
                            owner=owner, noun=noun, text=text)
    except _Refused as exc:
        grammar = _grammar_text(variables, functions, constants)
        raise ValueError(f"{owner}: cannot parse {noun} {text!r}: {exc}. {grammar}, "
                         f"e.g. {example!r}.") from None
    except _Unsupported as exc:
        raise ValueError(_unsupported_message(owner, noun, text, str(exc), accepted)) from None
    except RecursionError:
        raise ValueError(f"{owner}: cannot parse {noun} {text!r}: it is nested too deeply.") from None
    except ArithmeticError as exc:  # sympy's arithmetic on the numbers: x % 0, 2**1e30
        raise ValueError(f"{owner}: {noun} {text!r} has no finite real value to compute "
                         f"({type(exc).__name__}: {exc}); change its numbers.") from None
    if parser.unknown:
        article = "an" if noun[0] in "aeiou" else "a"
        raise ValueError(
            f"{owner}: {noun} {text!r} uses unknown symbol(s) {', '.join(sorted(parser.unknown))}; "
            f"{article} {noun} may only use {_variables_text(variables)}."
        )
    return expr


def check_supported(expr, symbols, functions, constants, *, owner, noun, text):
    """Raise a ValueError for any part of ``expr`` that predict and the exports cannot evaluate.

    The parser builds only the allowed operations, but sympy's own simplification
    can leave a number no law evaluates (``sqrt(-1)`` is ``I``, ``1/0`` is
    ``zoo``) or one beyond a double (``1e400``).
    """
    symbols = set(symbols)
    heads = (sympy.Add, sympy.Mul, sympy.Pow, sympy.Mod,
             *(f for f in functions.values() if isinstance(f, type)))
    allowed_constants = set(constants.values())
    for node in sympy.preorder_traversal(expr):
        if node in symbols or isinstance(node, heads):
            continue
        if node.is_Number:
            if node.is_real and node.is_finite:
                if abs(float(node)) < float("inf"):
                    continue
                what = f"the number {_short(node)} (beyond the range of a double)"
            else:
                what = f"the number {node}"
        elif node in allowed_constants:
            continue
        elif node.is_Function or isinstance(node, sympy.Basic) and node.args:
            what = f"the function {type(node).__name__}"
        else:
            what = f"the symbol or constant {node}"
        raise ValueError(_unsupported_message(owner, noun, text, what,
                                              _accepted_text(functions, constants)))


def _short(number):
    """``number`` to 3 digits (``1.00E+400``); plain for exponents beyond ``decimal``'s."""
    short = sympy.Float(number, 3)
    try:
        return f"{short}"
    except ArithmeticError:
        return str(short)


def _unsupported_message(owner, noun, text, what, accepted):
    return (f"{owner}: {noun} {text!r} uses {what}, which is not supported (predict and every "
            f"export must evaluate it); the accepted ones are {accepted}.")


def _accepted_text(functions, constants):
    return (", ".join(sorted(functions)) + ", the operators + - * / ** % and the constants "
            + ", ".join(constants))


def _variables_text(variables):
    names = ", ".join(repr(name) for name in variables)
    return f"the variable {names}" if len(variables) == 1 else f"the variables {names}"


def _grammar_text(variables, functions, constants):
    return (f"Write it in Python syntax with numbers, {_variables_text(variables)}, the constants "
            f"{', '.join(constants)}, parentheses, the operators + - * / ** % (or ^ for **) "
            f"and the functions {', '.join(sorted(functions))}")
