"""The compiler's second pass: refusing, with its line, whatever the sandbox forbids.

:class:`StaticCheck` walks the prepared syntax tree before anything runs and refuses imports
other than torch/math/typing, attribute names that no whitelist allows (``x.numpy``,
``torch.load``), attribute assignment outside a plain class's methods, generators and
coroutines (their suspended code would run later, outside the call and its limits), classes
with bases, keywords or decorators, and unsafe builtins (``open``, ``globals``, ``hash``,
...), even in a branch the smoke test never reaches.
"""

from __future__ import annotations

import ast

from envs.registry import did_you_mean
from rf_gym.reward.errors import RewardCodeError, line_text
from rf_gym.reward.guards import (
    ALLOWED_ATTRIBUTE_NAMES,
    FORBIDDEN_BUILTINS,
    forbidden_builtin_message,
    import_refusal,
)
from rf_gym.reward.safe_torch import MODULES, SafeModule


def refuse(node: ast.AST, detail: str, lines: list[str], kind: str = "forbidden"
            ) -> RewardCodeError:
    lineno = getattr(node, "lineno", None)
    return RewardCodeError(kind, detail, lineno, line_text(lines, lineno))


class StaticCheck(ast.NodeVisitor):
    """Refuses imports, attributes and builtins outside the sandbox, with their lines."""

    def __init__(self, lines: list[str], bound: set[str], class_attributes: set[str]) -> None:
        self.lines = lines
        # torch and math are in scope without an import (make_globals)
        self.aliases: dict[str, SafeModule] = {
            name: MODULES[name] for name in ("torch", "math") if name not in bound}
        self.bound = bound  # the tree's _bound_names
        self.class_attributes = class_attributes  # public names candidate classes define
        self.selves: list[str | None] = []  # the instance parameter of each enclosing def

    def visit_ClassDef(self, node: ast.ClassDef) -> None:
        if node.bases or node.keywords or node.decorator_list:
            raise refuse(node, f"class {node.name}: reward-code classes are plain (no base "
                          "classes, keywords or decorators)", self.lines)
        for item in node.body:
            if isinstance(item, ast.FunctionDef):
                if item.decorator_list:
                    raise refuse(item, f"method {item.name} of class {node.name} may not "
                                  "have decorators in reward code", self.lines)
                args = item.args.posonlyargs + item.args.args
                self.selves.append(args[0].arg if args else None)
                self.generic_visit(item)
                self.selves.pop()
            elif isinstance(item, (ast.Assign, ast.Pass, ast.Expr)):
                self.visit(item)
            else:
                raise refuse(item, f"class {node.name} may hold only assignments and methods "
                              "in reward code", self.lines)

    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:
        self.selves.append(None)  # a nested def is no method: its attributes stay refused
        self.generic_visit(node)
        self.selves.pop()

    def visit_Lambda(self, node: ast.Lambda) -> None:
        self.visit_FunctionDef(node)  # type: ignore[arg-type]

    def _refuse_suspending(self, node: ast.AST) -> None:
        raise refuse(node, "generators and coroutines (yield, await, async) are not allowed "
                      "in reward code: their suspended code would run later, outside the call "
                      "and its limits; build and return a list instead", self.lines)

    visit_Yield = visit_YieldFrom = visit_Await = _refuse_suspending
    visit_AsyncFunctionDef = visit_AsyncFor = visit_AsyncWith = _refuse_suspending

    def run(self, tree: ast.Module) -> None:
        """Checks the whole tree; raises the first problem found."""
        self.visit(tree)

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            if alias.name not in MODULES:
                raise refuse(node, import_refusal(alias.name), self.lines)
            top = alias.name.partition(".")[0]
            name = alias.asname or top
            self.aliases[name] = MODULES[alias.name if alias.asname else top]

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        module = MODULES.get(node.module or "")
        if node.level or module is None:
            raise refuse(node, import_refusal("." * node.level + (node.module or "")), self.lines)
        for alias in node.names:
            if alias.name not in module.members:
                raise refuse(node, module.missing_message(alias.name), self.lines)
            member = module.members[alias.name]
            if isinstance(member, SafeModule):
                self.aliases[alias.asname or alias.name] = member

    def visit_Attribute(self, node: ast.Attribute) -> None:
        self.generic_visit(node)  # inner attributes first: `x.numpy().ctypes` names numpy
        if node.attr.startswith("_"):
            detail = f"attribute '{node.attr}' is not allowed (no names starting with '_')"
            raise refuse(node, detail, self.lines)
        if not isinstance(node.ctx, ast.Load):
            method_self = self.selves[-1] if self.selves else None
            if not (isinstance(node.value, ast.Name) and node.value.id == method_self):
                raise refuse(node, f"assigning to attribute '{node.attr}' is not allowed "
                              "(only to self.<name> in a method of a class the code defines)",
                              self.lines)
            return
        owner = self._module_of(node.value)
        if owner is not None and node.attr not in owner.members:
            raise refuse(node, owner.missing_message(node.attr), self.lines)
        if node.attr not in ALLOWED_ATTRIBUTE_NAMES and node.attr not in self.class_attributes:
            raise refuse(node, _attribute_refusal(node.attr), self.lines)

    def visit_Name(self, node: ast.Name) -> None:
        if node.id in FORBIDDEN_BUILTINS and node.id not in self.bound:
            raise refuse(node, forbidden_builtin_message(node.id), self.lines)

    def _module_of(self, node: ast.AST) -> SafeModule | None:
        """The sandboxed module an expression like ``torch.nn`` denotes, if any."""
        if isinstance(node, ast.Name) and node.id not in self.bound:
            return self.aliases.get(node.id)
        if isinstance(node, ast.Attribute):
            owner = self._module_of(node.value)
            member = owner.members.get(node.attr) if owner is not None else None
            return member if isinstance(member, SafeModule) else None
        return None


def _attribute_refusal(attr: str) -> str:
    hint = did_you_mean(attr, ALLOWED_ATTRIBUTE_NAMES, n=3)
    return (
        f"attribute '{attr}' is not allowed in reward code (tensors allow math, reductions, "
        f"shape ops, .item(), .tolist() and .to(); no .numpy(), storage, hooks, file or "
        f"interpreter access){hint}"
    )


def class_attributes(tree: ast.Module) -> set[str]:
    """Public names that classes in the code define: class-level assignments, methods, and
    ``self.<name>`` assignments (what reading ``obj.<name>`` may then name)."""
    names: set[str] = set()
    for cls in ast.walk(tree):
        if not isinstance(cls, ast.ClassDef):
            continue
        for node in ast.walk(cls):
            if isinstance(node, ast.FunctionDef):
                names.add(node.name)
            elif isinstance(node, ast.Attribute) and not isinstance(node.ctx, ast.Load):
                names.add(node.attr)
        for item in cls.body:
            if isinstance(item, ast.Assign):
                names.update(t.id for t in item.targets if isinstance(t, ast.Name))
    return {name for name in names if not name.startswith("_")}
