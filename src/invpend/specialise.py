"""Python source specialised to known integer values: constants folded, dead branches dropped.

The compiled loop (:mod:`invpend.compiled`) writes its per-step kernel once,
for every configuration, with the configuration read from the run's header
(``H[H_CTRL]``, ``H[H_NE]``, ...). For one configuration those reads are
constants; replacing them by their values and dropping the branches they
decide gives numba a kernel with fixed loop counts and no dispatch on the
kind of controller or estimator, which costs about half as much per step
and types in less time. Only integer bookkeeping is folded (names bound to
ints, comparisons, index arithmetic); floating-point expressions are left
as written, so the specialised kernel computes exactly what the generic one
does.

:func:`specialise` is the whole interface.
"""

from __future__ import annotations

import ast
import re

__all__ = ["specialise"]


def specialise(source: str, reads: dict[str, int], constants: dict[str, int]) -> str:
    """``source`` with ``H[NAME]`` for each NAME of ``reads`` replaced by its value, then folded.

    ``constants``: module-level names (ints) that may be replaced by their
    values wherever they are read. Within a function, a local name assigned
    exactly once, to an expression that folds to a constant, is a constant
    too; an ``if`` (or ``x if c else y``, ``and``/``or``) whose condition
    folds is replaced by the branch it takes, and a block ends after a taken
    branch that returns.
    """
    for name, value in reads.items():
        source = re.sub(rf"\bH\[{name}\]", repr(int(value)), source)
    tree = _Fold(constants).visit(ast.parse(source))
    return ast.unparse(ast.fix_missing_locations(tree))


def _single_assignments(function: ast.FunctionDef) -> set[str]:
    counts: dict[str, int] = {}
    for node in ast.walk(function):
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            counts[node.id] = counts.get(node.id, 0) + 1
        elif isinstance(node, ast.AugAssign) and isinstance(node.target, ast.Name):
            counts[node.target.id] = 2
    return {name for name, count in counts.items() if count == 1}


class _Fold(ast.NodeTransformer):
    def __init__(self, constants: dict[str, int]):
        self.constants = dict(constants)
        self.single: set[str] = set()

    def folded(self, expr: ast.expr) -> tuple[bool, object]:
        """(True, value) if ``expr`` is made of integer and boolean constants only, else (False, None)."""
        expr = self.visit(expr)
        for node in ast.walk(expr):
            if isinstance(node, ast.Constant) and type(node.value) not in (int, bool):
                return False, None
            if not isinstance(node, (ast.Constant, ast.BinOp, ast.UnaryOp, ast.BoolOp, ast.Compare, ast.operator,
                                     ast.unaryop, ast.boolop, ast.cmpop, ast.expr_context)):
                return False, None
        return True, eval(compile(ast.Expression(expr), "<specialise>", "eval"), {"__builtins__": {}})  # noqa: S307  (integer constants only, checked above)

    def visit_FunctionDef(self, node: ast.FunctionDef) -> ast.FunctionDef:
        outer, self.constants = self.constants, dict(self.constants)
        self.single = _single_assignments(node)
        node.body = self.block(node.body) or [ast.Pass()]
        self.constants = outer
        return node

    def visit_Name(self, node: ast.Name) -> ast.expr:
        if isinstance(node.ctx, ast.Load) and node.id in self.constants:
            return ast.copy_location(ast.Constant(self.constants[node.id]), node)
        return node

    def visit_IfExp(self, node: ast.IfExp) -> ast.expr:
        known, value = self.folded(node.test)
        if known:
            return self.visit(node.body if value else node.orelse)
        return self.generic_visit(node)

    def visit_BoolOp(self, node: ast.BoolOp) -> ast.expr:
        """Operands that fold are dropped, or decide the whole (the operands have no side effects here)."""
        deciding = isinstance(node.op, ast.Or)
        kept = []
        for operand in node.values:
            known, value = self.folded(operand)
            if not known:
                kept.append(self.visit(operand))
            elif bool(value) == deciding:
                return ast.copy_location(ast.Constant(deciding), node)
        if not kept:
            return ast.copy_location(ast.Constant(not deciding), node)
        node.values = kept
        return node if len(kept) > 1 else kept[0]

    def assigned_constants(self, stmt: ast.stmt) -> dict[str, object] | None:
        """``{name: value}`` when ``stmt`` binds single-assignment names to folding expressions only."""
        if not isinstance(stmt, ast.Assign) or len(stmt.targets) != 1:
            return None
        target, value = stmt.targets[0], stmt.value
        if isinstance(target, ast.Name):
            pairs = [(target, value)]
        elif isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple) and len(target.elts) == len(value.elts):
            pairs = list(zip(target.elts, value.elts, strict=True))
        else:
            return None
        out = {}
        for name, expr in pairs:
            if not isinstance(name, ast.Name) or name.id not in self.single:
                return None
            known, folded = self.folded(expr)
            if not known:
                return None
            out[name.id] = folded
        return out

    def block(self, stmts: list[ast.stmt]) -> list[ast.stmt]:
        out: list[ast.stmt] = []
        for stmt in stmts:
            if isinstance(stmt, ast.If):
                known, value = self.folded(stmt.test)
                if known:
                    taken = self.block(stmt.body if value else stmt.orelse)
                    out += taken
                    if taken and isinstance(taken[-1], ast.Return):
                        break
                    continue
            bound = self.assigned_constants(stmt)
            if bound is not None:
                self.constants.update(bound)
                continue
            out.append(self.statement(stmt))
        return out

    def statement(self, stmt: ast.stmt) -> ast.stmt:
        for name, value in ast.iter_fields(stmt):
            if isinstance(value, list) and value and isinstance(value[0], ast.stmt):
                setattr(stmt, name, self.block(value) or [ast.Pass()])
            elif isinstance(value, list):
                setattr(stmt, name, [self.visit(v) if isinstance(v, ast.AST) else v for v in value])
            elif isinstance(value, ast.AST):
                setattr(stmt, name, self.visit(value))
        return stmt
