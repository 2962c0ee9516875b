"""Command lines from config dataclasses: nested fields, tuples, help text, bad values."""
from dataclasses import dataclass, field

import pytest

from sncbf_mj.common.cli import field_docs, parse_dataclass


@dataclass(frozen=True)
class Inner:
    gain: float = 0.5
    """Repulsion strength [m]."""
    speeds: tuple[float, float] = (0.5, 1.5)
    """[m/s] range of speeds."""
    names: tuple[str, ...] = ("a", "b")

    def __post_init__(self):
        if self.gain < 0:
            raise ValueError(f"gain must be >= 0, got {self.gain}")


@dataclass(frozen=True)
class Outer:
    inner: Inner = field(default_factory=Inner)
    seed: int = 0
    """First seed."""
    video: bool = True


def test_nested_and_tuple_fields_become_flags():
    a = parse_dataclass(Outer, ["--gain", "2", "--speeds", "1", "3", "--names", "x", "y", "z",
                                "--seed", "4", "--no-video"])
    assert a == Outer(Inner(2.0, (1.0, 3.0), ("x", "y", "z")), 4, False)
    assert parse_dataclass(Outer, []) == Outer()


def test_help_shows_each_fields_docstring_and_default(capsys):
    with pytest.raises(SystemExit):
        parse_dataclass(Outer, ["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "Repulsion strength [m]. (default: 0.5)" in out
    assert "[m/s] range of speeds. (default: 0.5 1.5)" in out
    assert "First seed. (default: 0)" in out
    assert field_docs(Inner)["gain"] == "Repulsion strength [m]."


def test_a_value_the_config_rejects_is_a_usage_error_naming_it(capsys):
    with pytest.raises(SystemExit) as e:
        parse_dataclass(Outer, ["--gain", "-1"])
    assert e.value.code == 2 and "gain must be >= 0, got -1.0" in capsys.readouterr().err


def test_two_fields_with_one_flag_name_are_refused():
    @dataclass(frozen=True)
    class Clash:
        inner: Inner = field(default_factory=Inner)
        gain: float = 1.0

    with pytest.raises(TypeError, match="--gain would come from both inner.gain and gain"):
        parse_dataclass(Clash, [])


def test_every_experiment_parses_its_defaults():
    """Every `python -m experiments.X` command takes its flags through the shared CLI: a
    settings dataclass whose defaults parse back to themselves, and no parser of its own."""
    import importlib
    import inspect
    import pkgutil

    import experiments
    commands = [m.name for m in pkgutil.iter_modules(experiments.__path__)
                if not m.name.startswith("report_")]
    assert len(commands) >= 15
    for name in commands:
        module = importlib.import_module(f"experiments.{name}")
        assert "argparse" not in inspect.getsource(module), f"experiments.{name} parses its own flags"
        if hasattr(module, "parse_args"):
            a = module.parse_args([])
        else:
            assert hasattr(module, "Args"), f"experiments.{name} has neither parse_args nor Args"
            a = parse_dataclass(module.Args, [])
        assert a == type(a)(), name
