"""Two per-process memos for Taichi 1.7.4's kernel front end; nothing about the kernels changes.

Every kernel takes the solver as a compile-time (template) argument, so Taichi makes a new
instance of every kernel, and of every ``ti.func`` it calls, for each new ``Solver``. For each
instance it reads the function's source lines again (``inspect``, tokenising the whole file) and
formats a debug position, with a caret line drawn by ``textwrap``, for every node of the syntax
tree. Both depend only on the source, which does not change while a process runs, yet they were
about 30 % of the time it took to make and run a small scene's solver (a test's 20 x 10 particles:
51 s without the memos, 41 s with the positions memoized, 36 s with both, on the 2-core machine
while it ran other jobs).

``install()`` memoizes the two: the source lines per function object, and each position's text
per (file, function, node coordinates). The memoized values are the strings Taichi would have
made, so its error messages are unchanged; the syntax tree is still parsed afresh for every
instance (Taichi writes into it). Applied only to the Taichi version it was written for (the
project pins it); with any other it does nothing.
"""
from __future__ import annotations

TAICHI_VERSION = (1, 7, 4)
_installed = False


def install() -> bool:
    """Memoize the two steps (once per process); whether they are memoized."""
    global _installed
    if _installed:
        return True
    import taichi as ti
    if tuple(ti.__version__) != TAICHI_VERSION:
        return False
    try:
        from taichi.lang import kernel_impl
        from taichi.lang.ast import ast_transformer_utils as utils
        context = utils.ASTTransformerContext
        read_lines, read_file, position = kernel_impl.getsourcelines, kernel_impl.getsourcefile, context.get_pos_info
    except (ImportError, AttributeError):
        return False

    lines_memo: dict = {}
    file_memo: dict = {}
    position_memo: dict = {}

    def getsourcelines(obj):
        key = _code_key(obj)
        if key is None:
            return read_lines(obj)
        if key not in lines_memo:
            src, start = read_lines(obj)
            lines_memo[key] = (tuple(src), start)
        src, start = lines_memo[key]
        return list(src), start

    def getsourcefile(obj):
        key = _code_key(obj)
        if key is None:
            return read_file(obj)
        if key not in file_memo:
            file_memo[key] = read_file(obj)
        return file_memo[key]

    def get_pos_info(self, node):
        body = getattr(node, "body", None)
        key = (self.file, self.lineno_offset, self.indent, self.func.func.__qualname__, type(node).__name__,
               node.lineno, node.col_offset, getattr(node, "end_lineno", None), getattr(node, "end_col_offset", None),
               body[0].lineno if isinstance(body, list) and body else None)
        text = position_memo.get(key)
        if text is None:
            text = position_memo[key] = position(self, node)
        return text

    kernel_impl.getsourcelines, kernel_impl.getsourcefile = getsourcelines, getsourcefile
    context.get_pos_info = get_pos_info
    _installed = True
    return True


def _code_key(obj):
    """A key that names one piece of source: the function's code object (what ``inspect`` reads
    the lines of), or None for anything else (left to Taichi)."""
    return getattr(obj, "__code__", None)
