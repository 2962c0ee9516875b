"""Tables derived from the code's own definitions, for `experiments.report`'s `derived`
blocks: the robot registry and the named SN-CBF compositions. A setting is defined once,
in code, and every page that shows it reads it from there.
"""
from __future__ import annotations

import ast
import dataclasses
import inspect
import re
import textwrap
from functools import lru_cache

import numpy as np

from sncbf_mj.controllers.compositions import COMPOSITIONS
from sncbf_mj.robots.registry import ROBOTS


def _number(value: float) -> str:
    """A bound as the docs write it: multiples of pi by name, others to 3 digits."""
    for k, name in ((1, "pi"), (0.5, "pi/2")):
        if np.isclose(abs(value), k * np.pi):
            return ("-" if value < 0 else "") + name
    return f"{value:g}"


def _action(robot) -> str:
    """'vx, vy [m/s] in [-1.5, 1.5]' when components share units and bounds, else each."""
    lo, hi, units = robot.action_low, robot.action_high, robot.action_units
    if len(set(units)) == 1 and np.allclose(lo, lo[0]) and np.allclose(hi, hi[0]):
        return (f"{', '.join(robot.action_names)} [{units[0]}] in "
                f"[{_number(lo[0])}, {_number(hi[0])}]")
    return ", ".join(f"{n} [{u}] in [{_number(a)}, {_number(b)}]"
                     for n, u, a, b in zip(robot.action_names, units, lo, hi))


def robots() -> str:
    """Every registered robot: asset, what it is (its class docstring's first sentence),
    action names with units and bounds, state names, footprint radius."""
    lines = ["| name | asset | what it is | action (units, bounds) | state | radius [m] |",
             "|---|---|---|---|---|---|"]
    for name, cls in ROBOTS.items():
        doc = inspect.getdoc(cls) or ""
        what = re.split(r"(?<=\.)\s", " ".join(doc.split("\n\n")[0].split()), maxsplit=1)[0]
        lines.append(f"| `{name}` | `{cls.asset}` | {what} | {_action(cls)} | "
                     f"{', '.join(cls.state_names)} | {cls.radius:.2f} |")
    return "\n".join(lines) + "\n"


@lru_cache(maxsize=None)
def _units(cls: type) -> dict[str, str]:
    """{field: unit} from the '[unit]' that opens each field's docstring in cls's source."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body, out = tree.body[0].body, {}
    for stmt, nxt in zip(body, body[1:]):
        if (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)
                and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)):
            unit = re.match(r"\s*\[([^\]]+)\]", str(nxt.value.value))
            if unit:
                out[stmt.target.id] = unit.group(1)
    return out


def _flatten(config, prefix: str = "") -> dict[str, tuple[object, str]]:
    """{dotted field: (value, unit)} of a nested config dataclass; a None sub-config is one
    row ('off')."""
    out = {}
    for f in dataclasses.fields(config):
        value, key = getattr(config, f.name), prefix + f.name
        if dataclasses.is_dataclass(value):
            out.update(_flatten(value, key + "."))
        else:
            out[key] = (value, _units(type(config)).get(f.name, ""))
    return out


def compositions() -> str:
    """Every SNCBFConfig field under each named composition; bold where they differ."""
    names = list(COMPOSITIONS)
    flat = {n: _flatten(c) for n, c in COMPOSITIONS.items()}
    keys = list(flat[names[0]])
    for n in names[1:]:
        keys += [k for k in flat[n] if k not in keys]
    lines = [f"| setting | unit | {' | '.join(f'`{n}`' for n in names)} |",
             "|---|---|" + "---|" * len(names)]
    for key in keys:
        cells = [flat[n].get(key, (None, ""))[0] for n in names]
        text = ["off" if v is None else f"{v:g}" if isinstance(v, float) else str(v)
                for v in cells]
        if len(set(text)) > 1:
            text = [f"**{t}**" for t in text]
        unit = next((flat[n][key][1] for n in names if key in flat[n]), "")
        lines.append(f"| `{key}` | {unit} | {' | '.join(text)} |")
    return "\n".join(lines) + "\n"


TABLES = {"robots": robots, "compositions": compositions}
