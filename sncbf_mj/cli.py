"""Command lines built from frozen config dataclasses: one `--flag` per field."""
from __future__ import annotations

import argparse
import dataclasses


def parse_dataclass(cls, argv=None, description: str = ""):
    """An instance of `cls` with fields overridden by `--field-name value` flags.

    Only fields with int, float, str or bool defaults become flags."""
    p = argparse.ArgumentParser(description=description)
    for f in dataclasses.fields(cls):
        kind = type(f.default)
        if kind not in (int, float, str, bool):
            continue
        flag = "--" + f.name.replace("_", "-")
        if kind is bool:
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default)
        else:
            p.add_argument(flag, type=kind, default=f.default)
    return cls(**vars(p.parse_args(argv)))
