"""From candidate source to a restricted code object, refusing what the sandbox forbids.

Three passes over the syntax tree, all before anything runs:

1. :class:`_Prepare` strips type hints (they are never needed to run, and evaluating them
   would need ``typing`` internals), drops ``from __future__`` imports, spells out
   ``from <sandboxed module> import *``, rewrites augmented assignment to an item or slice
   (``r[mask] += 1.0``, which RestrictedPython refuses) into Python's own three steps, turns
   a bare ``except:`` into ``except Exception:`` (so no handler can swallow the sandbox's own
   limits) and ``a @ b`` into a size-checked call.
2. :class:`_StaticCheck` refuses imports other than torch/math/typing, attribute names that no
   whitelist allows (``x.numpy``, ``torch.load``), attribute assignment outside a plain
   class's methods, generators and coroutines (their suspended code would run later, outside
   the call and its limits), classes with bases, keywords or decorators, and unsafe builtins
   (``open``, ``globals``, ``hash``, ...), each with the line where it appears, even in a
   branch the smoke test never reaches.
3. RestrictedPython's transformer (subclassed by :class:`_Transformer` to count ``while`` passes)
   rewrites attribute, item and iteration access into calls of the guards in ``guards.py``.

Whatever Python raises while checking (a ``RecursionError`` on absurdly nested code, say) is a
:class:`RewardCodeError`; code nested deeper than :data:`MAX_NESTING` is refused, with its
line, before any recursive pass sees it.
"""

from __future__ import annotations

import ast
import math
import re
import types

from RestrictedPython import RestrictingNodeTransformer, compile_restricted_exec

from rf_gym.reward.errors import FILENAME, RewardCodeError, line_text
from rf_gym.reward.safe_torch import MODULES
from rf_gym.reward.static_check import StaticCheck as _StaticCheck
from rf_gym.reward.static_check import class_attributes
from rf_gym.reward.static_check import refuse as _refuse

MAX_CODE_CHARS = 100_000
MAX_NESTING = 100
"""Deepest nesting of syntax-tree nodes accepted (the LLM-written corpus reaches 11)."""


def compile_candidate(code: str) -> types.CodeType:
    """Checks and compiles candidate source.

    Args:
        code: The full candidate program (imports, helpers, ``compute_reward``).

    Returns:
        The restricted module code object, compiled under the filename ``<reward>``.

    Raises:
        RewardCodeError: kind ``syntax`` if it does not parse, ``forbidden`` if it uses
            anything outside the sandbox.
    """
    lines = code.splitlines()
    tree = _parse(code, lines)
    try:
        return _check_and_compile(tree, lines)
    except RewardCodeError:
        raise
    except Exception as exc:  # noqa: BLE001 - whatever Python raises is the code's fault
        raise RewardCodeError(
            "syntax", f"cannot compile the code ({type(exc).__name__}: {exc})"[:600]) from None


def _check_and_compile(tree: ast.Module, lines: list[str]) -> types.CodeType:
    bound, needs_prepare, has_class = _survey(tree, lines)
    if needs_prepare:  # most code has nothing to prepare: skip that pass
        prepare = _Prepare(lines)
        tree = prepare.visit(tree)
        if prepare.new_nodes:
            tree = ast.fix_missing_locations(tree)
        bound = _bound_names(tree)
    _StaticCheck(lines, bound, class_attributes(tree) if has_class else set()).run(tree)
    result = compile_restricted_exec(tree, FILENAME, policy=_Transformer)
    if result.errors:
        raise _restriction_error(result.errors[0], lines)
    return result.code


def _parse(code: str, lines: list[str]) -> ast.Module:
    if len(code) > MAX_CODE_CHARS:
        raise RewardCodeError("syntax", f"the code is longer than {MAX_CODE_CHARS:,} characters")
    try:
        return ast.parse(code, FILENAME)
    except SyntaxError as exc:
        text = line_text(lines, exc.lineno) or (exc.text or "").strip() or None
        raise RewardCodeError(
            "syntax", f"{type(exc).__name__}: {exc.msg}", exc.lineno, text
        ) from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise RewardCodeError("syntax", f"cannot parse the code ({exc})") from None


def _restriction_error(message: str, lines: list[str]) -> RewardCodeError:
    match = re.match(r"Line (\d+): (.*)", message, re.S)
    if not match:
        return RewardCodeError("forbidden", message)
    lineno = int(match.group(1))
    return RewardCodeError("forbidden", match.group(2), lineno, line_text(lines, lineno))


class _Prepare(ast.NodeTransformer):
    """Strips hints and ``__future__`` imports, expands star imports of sandboxed modules,
    rewrites item augmented assignment, bare ``except:`` and ``@``."""

    def __init__(self, lines: list[str]) -> None:
        self.lines = lines
        self.rewrites = 0
        self.new_nodes = False  # then they need locations

    def visit_FunctionDef(self, node: ast.FunctionDef) -> ast.AST:
        args = node.args
        for arg in [*args.posonlyargs, *args.args, *args.kwonlyargs, args.vararg, args.kwarg]:
            if arg is not None:
                arg.annotation = None
        node.returns = None
        return self.generic_visit(node)

    def visit_AnnAssign(self, node: ast.AnnAssign) -> ast.AST:
        self.new_nodes = True
        if node.value is None:
            return ast.copy_location(ast.Pass(), node)
        assign = ast.Assign(targets=[node.target], value=node.value)
        return self.generic_visit(ast.copy_location(assign, node))

    def visit_ImportFrom(self, node: ast.ImportFrom) -> ast.AST:
        if node.module == "__future__":
            self.new_nodes = True
            return ast.copy_location(ast.Pass(), node)
        module = MODULES.get(node.module or "")
        if module is not None and not node.level and [a.name for a in node.names] == ["*"]:
            self.new_nodes = True
            names = [ast.alias(name) for name in sorted(module.members) if name.isidentifier()]
            return ast.copy_location(ast.ImportFrom(node.module, names, 0), node)
        return node

    def visit_AugAssign(self, node: ast.AugAssign) -> ast.AST | list[ast.stmt]:
        """``x[k] op= v`` as ``t = x; i = k; value = t[i]; value op= v; t[i] = value``:
        ``x`` and ``k`` are evaluated once and the in-place operator is the one Python would
        call, so a view (``x[:, 0] *= 2``) and a masked copy (``r[mask] += 1``) both behave
        as in plain Python."""
        self.generic_visit(node)
        if not isinstance(node.target, ast.Subscript):
            return node
        self.new_nodes = True
        self.rewrites += 1
        tag = f"_rfaug{self.rewrites}"
        target, key, value = (f"{tag}t", f"{tag}k", f"{tag}v")

        def name(n: str, ctx: ast.expr_context) -> ast.Name:
            return ast.Name(n, ctx())

        def item(ctx: ast.expr_context) -> ast.Subscript:
            return ast.Subscript(name(target, ast.Load), name(key, ast.Load), ctx())

        steps = [
            ast.Assign([name(target, ast.Store)], node.target.value),
            ast.Assign([name(key, ast.Store)], _index_value(node.target.slice)),
            ast.Assign([name(value, ast.Store)], item(ast.Load)),
            ast.AugAssign(name(value, ast.Store), node.op, node.value),
            ast.Assign([item(ast.Store)], name(value, ast.Load)),
        ]
        return [ast.copy_location(step, node) for step in steps]

    def visit_ExceptHandler(self, node: ast.ExceptHandler) -> ast.AST:
        """A bare ``except:`` catches ``Exception`` only: the sandbox's own limits are
        ``BaseException``s, and no handler may swallow them."""
        if node.type is None:
            self.new_nodes = True
            node.type = ast.copy_location(ast.Name("Exception", ast.Load()), node)
        return self.generic_visit(node)

    def visit_BinOp(self, node: ast.BinOp) -> ast.AST:
        """``a @ b`` as ``_matmul_(a, b)``, which checks the result's size first."""
        self.generic_visit(node)
        if not isinstance(node.op, ast.MatMult):
            return node
        self.new_nodes = True
        call = ast.Call(ast.Name("_matmul_", ast.Load()), [node.left, node.right], [])
        return ast.copy_location(call, node)


def _index_value(index: ast.expr) -> ast.expr:
    """A subscript's index as an ordinary expression (``a:b`` becomes ``slice(a, b)``)."""
    if isinstance(index, ast.Slice):
        parts = [p if p is not None else ast.Constant(None)
                 for p in (index.lower, index.upper, index.step)]
        return ast.Call(ast.Name("slice", ast.Load()), parts, [])
    if isinstance(index, ast.Tuple):
        return ast.Tuple([_index_value(e) for e in index.elts], ast.Load())
    return index


def _bound_names(tree: ast.Module) -> set[str]:
    """Names the candidate assigns, defines or takes as arguments (imports excluded)."""
    return _survey(tree)[0]


def _survey(tree: ast.Module, lines: list[str] | None = None) -> tuple[set[str], bool, bool]:
    """One walk: :func:`_bound_names`, whether :class:`_Prepare` has anything to do
    (annotations, a ``__future__`` or star import, an item augmented assignment, a bare
    ``except:``, a ``@``), and whether the code defines a class. Given the ``lines``, it also
    refuses code nested deeper than :data:`MAX_NESTING` (the later passes recurse, and would
    fail with a bare ``RecursionError``)."""
    bound: set[str] = set()
    prepare = has_class = False
    limit = MAX_NESTING if lines is not None else math.inf
    stack: list[tuple[ast.AST, int]] = [(tree, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > limit:
            raise _refuse(node, f"the code is nested more than {MAX_NESTING} levels deep",
                          lines or [], kind="syntax")
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))
        kind = type(node)
        if kind is ast.Name:
            if type(node.ctx) is not ast.Load:
                bound.add(node.id)
        elif kind is ast.arg:
            bound.add(node.arg)
            prepare = prepare or node.annotation is not None
        elif kind is ast.FunctionDef or kind is ast.AsyncFunctionDef:
            bound.add(node.name)
            prepare = prepare or node.returns is not None
        elif kind is ast.AnnAssign or kind is ast.ExceptHandler and node.type is None:
            prepare = True
        elif kind is ast.BinOp:
            prepare = prepare or type(node.op) is ast.MatMult
        elif kind is ast.ClassDef:
            bound.add(node.name)
            has_class = True
        elif kind is ast.ImportFrom:
            prepare = prepare or node.module == "__future__" or any(
                a.name == "*" for a in node.names)
        elif kind is ast.AugAssign:
            prepare = prepare or type(node.target) is ast.Subscript
    return bound, prepare, has_class


# Private names like `_helper` are allowed; dunders and names ending in `_` (the guards) are not.
_PRIVATE_NAME = re.compile(r"_[A-Za-z0-9](\w*[A-Za-z0-9])?")


class _Transformer(RestrictingNodeTransformer):
    """RestrictedPython's policy, plus a ``_tick_()`` call at the top of each ``while`` body
    and a ``_check_()`` call at the top of each function, lambda, ``except`` handler and
    ``finally`` block (see :mod:`rf_gym.reward.budget`).

    It also allows variable and function names with one leading underscore (``_helper``),
    which LLM replies use often; the guard names all end in ``_`` and stay refused.
    """

    def check_name(
        self, node: ast.AST, name: str | None, allow_magic_methods: bool = False
    ) -> None:
        if name is not None and name != "_print" and _PRIVATE_NAME.fullmatch(name):
            return
        if name == "_matmul_":  # what _Prepare writes for `a @ b`
            return
        super().check_name(node, name, allow_magic_methods)

    def visit_ClassDef(self, node: ast.ClassDef) -> ast.AST:
        """RestrictedPython's class node (built anew, at line 1) at the class's own line."""
        new = super().visit_ClassDef(node)
        for part in (new, *ast.walk(new.keywords[0])):  # the class and its metaclass= keyword
            ast.copy_location(part, node)
        return new

    def visit_While(self, node: ast.While) -> ast.AST:
        node = super().visit_While(node)
        node.body.insert(0, _guard_call("_tick_", node))
        return node

    def visit_FunctionDef(self, node: ast.FunctionDef) -> ast.AST:
        node = super().visit_FunctionDef(node)
        node.body.insert(0, _guard_call("_check_", node.body[0]))
        return node

    def visit_Lambda(self, node: ast.Lambda) -> ast.AST:
        """``lambda: body`` as ``lambda: _check_() or body``."""
        node = super().visit_Lambda(node)
        check = _guard_call("_check_", node.body).value
        node.body = ast.copy_location(ast.BoolOp(ast.Or(), [check, node.body]), node.body)
        return node

    def visit_ExceptHandler(self, node: ast.ExceptHandler) -> ast.AST:
        node = super().visit_ExceptHandler(node)
        node.body.insert(0, _guard_call("_check_", node.body[0]))
        return node

    def visit_Try(self, node: ast.Try) -> ast.AST:
        return _check_finally(super().visit_Try(node))

    def visit_TryStar(self, node: ast.AST) -> ast.AST:
        return _check_finally(super().visit_TryStar(node))

    def visit_Starred(self, node: ast.Starred) -> ast.AST:
        """``*x`` as ``*_ordered_(x)`` (a set unpacks in one order)."""
        node = super().visit_Starred(node)
        if isinstance(node.ctx, ast.Load):
            node.value = _hook("_ordered_", node.value)
        return node

    def visit_FormattedValue(self, node: ast.FormattedValue) -> ast.AST:
        """An f-string field's value goes through ``_shown_`` with its conversion."""
        node = super().visit_FormattedValue(node)
        conversion = chr(node.conversion) if node.conversion > 0 else None
        node.value = _hook("_shown_", node.value, ast.Constant(conversion))
        node.conversion = -1
        return node

    def visit_BinOp(self, node: ast.BinOp) -> ast.AST:
        """``a % b`` as ``_mod_(a, b)`` (``%`` formatting shows values as ``_shown_``), and
        ``+``, ``*``, ``**``, ``<<`` as ``_arith_(op, a, b)`` (sizes checked first)."""
        node = super().visit_BinOp(node)
        if isinstance(node.op, ast.Mod):
            return _located(ast.Call(ast.Name("_mod_", ast.Load()), [node.left, node.right],
                                     []), node)
        symbol = _SIZED.get(type(node.op))
        if symbol is None or _sized_anyway(symbol, node):
            return node
        return _located(ast.Call(ast.Name("_arith_", ast.Load()),
                                 [ast.Constant(symbol), node.left, node.right], []), node)


_SIZED = {ast.Add: "+", ast.Mult: "*", ast.Pow: "**", ast.LShift: "<<"}


def _sized_anyway(symbol: str, node: ast.BinOp) -> bool:
    """Whether an operand that is a literal number already bounds the result: a float (or
    complex) literal makes ``*``, ``**`` and ``+`` float arithmetic or an error, and any
    number literal makes ``+`` no join of sequences (``0.5 * x``, ``x ** 2.0``, ``x + 1``
    are most of reward code's arithmetic, and need no hook)."""
    literals = [type(side.value) for side in (node.left, node.right)
                if isinstance(side, ast.Constant)]
    if symbol == "+":
        return any(kind in (int, float, complex) for kind in literals)
    return symbol != "<<" and any(kind in (float, complex) for kind in literals)


def _check_finally(node: ast.AST) -> ast.AST:
    """A ``try`` statement with ``_check_()`` at the top of its ``finally`` block, if any."""
    if getattr(node, "finalbody", None):
        node.finalbody.insert(0, _guard_call("_check_", node.finalbody[0]))
    return node


def _hook(name: str, *args: ast.expr) -> ast.Call:
    """The expression ``name(*args)`` at the first argument's location."""
    return _located(ast.Call(ast.Name(name, ast.Load()), list(args), []), args[0])


def _located(new: ast.AST, where: ast.AST) -> ast.AST:
    """``new`` and the nodes this module made for it (not the candidate's own, which have
    their locations) at ``where``'s location: ``fix_missing_locations`` would walk the
    candidate's subtrees again at every hook."""
    stack = [new]
    while stack:
        node = stack.pop()
        if getattr(node, "lineno", None) is None and "lineno" in node._attributes:
            ast.copy_location(node, where)
            stack.extend(ast.iter_child_nodes(node))
    return new


def _guard_call(name: str, where: ast.AST) -> ast.Expr:
    """The statement ``name()`` (one of the budget's hooks) at ``where``'s location."""
    return _located(ast.Expr(ast.Call(ast.Name(name, ast.Load()), [], [])), where)
