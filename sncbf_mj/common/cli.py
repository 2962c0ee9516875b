"""Command lines built from frozen config dataclasses: one `--flag` per leaf field.

Fields that are dataclasses themselves (e.g. `BarrierTrainingConfig.data`) are
flattened: their fields become flags under their own names, which must therefore be
unique across the tree. `--help` shows each field's docstring and default. Supported
leaf types: int, float, str, bool (`--x/--no-x`) and tuples (`--x A B ...`).
A value the config rejects (its __post_init__ raises ValueError) is reported as a usage
error naming the message, and the program exits with status 2.
"""
from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import textwrap


def field_docs(cls) -> dict[str, str]:
    """{field name: its docstring} of a dataclass, read from the source (the string
    literal right after a field, as in dm_control and this project)."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError, SyntaxError):
        return {}
    body = tree.body[0].body
    docs = {}
    for a, b in zip(body, body[1:]):
        if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name)
                and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant)
                and isinstance(b.value.value, str)):
            docs[a.target.id] = " ".join(b.value.value.split())
    return docs


def _leaves(obj, path=()):
    """(path, field, default value, doc) of every leaf field under dataclass instance obj."""
    docs = field_docs(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            yield from _leaves(value, path + (f.name,))
        else:
            yield path + (f.name,), f, value, docs.get(f.name, "")


def _add_flag(p: argparse.ArgumentParser, dest: str, f, value, doc: str) -> None:
    flag = "--" + f.name.replace("_", "-")
    shown = " ".join(map(str, value)) if isinstance(value, tuple) else value
    help_ = f"{doc} (default: {shown})".strip().replace("%", "%%")
    kind = type(value)
    if value is None:  # an optional number or string: None means "not given"
        kind = next((k for k in (int, float, str) if k.__name__ in str(f.type)), type(None))
    if kind is bool:
        p.add_argument(flag, dest=dest, action=argparse.BooleanOptionalAction, default=value,
                       help=help_)
    elif kind in (int, float, str):
        p.add_argument(flag, dest=dest, type=kind, default=value, help=help_, metavar=kind.__name__.upper())
    elif kind is tuple:
        variadic = "..." in str(f.type) or not value
        elem = type(value[0]) if value else str
        p.add_argument(flag, dest=dest, type=elem, nargs="+" if variadic else len(value),
                       default=value, help=help_, metavar=elem.__name__.upper())
    else:
        raise TypeError(f"config field {f.name!r} has a default of type {kind.__name__}, which "
                        "has no command-line form; give it an int, float, str, bool or tuple default")


def _build(obj, ns: argparse.Namespace, path=()):
    kw = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            kw[f.name] = _build(value, ns, path + (f.name,))
        else:
            v = getattr(ns, "__".join(path + (f.name,)))
            kw[f.name] = tuple(v) if isinstance(value, tuple) else v
    return type(obj)(**kw)


def parse_dataclass(cls, argv=None, description: str = "", base=None):
    """An instance of `cls` (built from its defaults, or from the instance `base`) with
    fields overridden by flags."""
    p = argparse.ArgumentParser(description=description,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    owner: dict[str, str] = {}
    base = cls() if base is None else base
    for path, f, value, doc in _leaves(base):
        where = ".".join(path)
        if f.name in owner:
            raise TypeError(f"flag --{f.name.replace('_', '-')} would come from both "
                            f"{owner[f.name]} and {where}; rename one of the fields")
        owner[f.name] = where
        _add_flag(p, "__".join(path), f, value, doc)
    ns = p.parse_args(argv)
    try:
        return _build(base, ns)
    except ValueError as exc:
        p.error(str(exc))


def _exit_on_sigterm(signum, frame):
    raise SystemExit(128 + signum)  # unwinds StagedRun: no partial run folder is left


def run_command(main, *args) -> None:
    """Run a command's `main(*args)`; SIGTERM exits as an exception does (a run folder
    being staged is removed, nothing half-written is left); a write that fails for a reason the user fixes
    outside the program (a full disk, a quota, a read-only or unwritable folder:
    common.io.WRITE_ERRNOS) ends it with one line naming the file and the fix, and exit
    status 1, instead of a traceback. Every result file is written atomically, so
    nothing written before is lost or left half-written."""
    import signal
    import sys
    import threading
    from sncbf_mj.common.io import WRITE_ERRNOS
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _exit_on_sigterm)
    try:
        main(*args)
    except OSError as exc:
        if exc.errno not in WRITE_ERRNOS:
            raise
        sys.exit(f"error: {exc.strerror or exc}")
