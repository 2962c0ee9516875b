"""What every controller shares: the protocol, its Decision, the registry, and the
candidate sampling and barrier scoring that sampling controllers and training use.

A controller sees only observations (`scenarios.base.Observation`), the robot's action
bounds and learned models; `make_controller(name, scenario, **settings)` builds one by
name. Controllers register themselves with `@register_controller(name)`.
"""
from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Protocol

import numpy as np
import torch

from sncbf_mj.models.aggregate import aggregate
from sncbf_mj.models.bmacbf import neighbour_set
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.models.dynamics_checkpoint import load_dynamics
from sncbf_mj.models.ensemble import load_barrier
from sncbf_mj.robots.base import Robot
from sncbf_mj.scenarios.base import Observation, StepInfo


@dataclass
class Decision:
    action: np.ndarray
    """The robot's action (m,), or a meta-action index for a scenario whose action_kind
    is "meta" (the highway)."""
    feasible: bool
    """False: no candidate was feasible, the robot brakes and the step is a failure."""
    n_feasible: int
    barrier: float
    """Aggregated barrier of the chosen candidate's predicted next state (nan when the
    controller has no barrier)."""
    kept: bool | None = None
    """Whether some candidate's predicted next state has an aggregated barrier > 0 (the
    filter's feasible set is not empty); None without a barrier filter. Over the
    decisions taken at states the previous decision judged B > 0 (its `barrier`), the
    fraction with kept is the learned set's measured forward invariance."""


class Controller(Protocol):
    def reset(self, state: np.ndarray) -> None:
        """Start an episode at ego state `state`."""

    def decide(self, obs: Observation) -> Decision: ...


# -- the registry --------------------------------------------------------------------
Factory = Callable[..., Controller]
_FACTORIES: dict[str, Factory] = {}
_ACTION_KINDS: dict[str, str] = {}
ACTION_KINDS = ("continuous", "meta")
"""What a scenario's step takes and a controller returns: the robot's action box, or a
meta-action index (the highway's)."""


def register_controller(name: str, actions: str = "continuous") -> Callable[[Factory], Factory]:
    """Decorator: `factory(scenario, *, generator, **settings) -> Controller` under `name`,
    for scenarios whose `action_kind` is `actions` (ACTION_KINDS)."""
    if actions not in ACTION_KINDS:
        raise ValueError(f"controller {name!r}: actions must be one of {ACTION_KINDS}, got {actions!r}")

    def add(factory: Factory) -> Factory:
        if name in _FACTORIES:
            raise ValueError(f"controller {name!r} is registered twice")
        _FACTORIES[name], _ACTION_KINDS[name] = factory, actions
        return factory
    return add


def controller_names(actions: str | None = None) -> tuple[str, ...]:
    """Registered controllers, all or those for one action kind (ACTION_KINDS)."""
    return tuple(n for n in _FACTORIES if actions is None or _ACTION_KINDS[n] == actions)


def controller_settings(name: str) -> tuple[str, ...]:
    """The settings (keyword arguments) controller `name` accepts."""
    params = inspect.signature(_factory(name)).parameters
    return tuple(p for p, v in params.items() if p not in ("scenario", "generator")
                 and v.kind is not inspect.Parameter.VAR_KEYWORD)


def unknown_settings(name: str, settings) -> list[str]:
    """The names in `settings` that controller `name` does not take (none when its
    factory takes **settings)."""
    params = inspect.signature(_factory(name)).parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return []
    return sorted(set(settings) - set(controller_settings(name)))


def _factory(name: str) -> Factory:
    """The registered factory `name`, or, for "package.module:attribute", that importable
    callable (a user's controller, used as if registered)."""
    if ":" in name:
        return imported_factory(name)
    try:
        return _FACTORIES[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; choose one of {controller_names()}, "
                         "or give an importable factory as package.module:function") from None


def imported_factory(path: str) -> Factory:
    """The callable `attribute` of `package.module` named by "package.module:attribute"."""
    module, _, attr = path.partition(":")
    if not module or not attr:
        raise ValueError(f"controller {path!r}: give an importable factory as "
                         "package.module:function")
    try:
        factory = getattr(importlib.import_module(module), attr)
    except ImportError as exc:
        raise ValueError(f"controller {path!r}: cannot import {module!r} ({exc}); put its "
                         "folder on PYTHONPATH or install its package") from exc
    except AttributeError:
        raise ValueError(f"controller {path!r}: module {module!r} has no {attr!r}") from None
    if not callable(factory):
        raise ValueError(f"controller {path!r} is not callable; it must be "
                         "factory(scenario, *, generator, **settings) -> Controller")
    return factory


def make_controller(name: str, scenario, generator: torch.Generator | None = None,
                    **settings) -> Controller:
    """A fresh controller for `scenario` (anything with a `.robot`).

    generator: the controller's sampling randomness (default: seeded with 0).
    settings: the controller's own, e.g. dynamics= and barrier= (checkpoint paths or
    loaded models) and candidates=; see `controller_settings(name)`."""
    factory = _factory(name)
    kind = getattr(scenario, "action_kind", "continuous")
    if name in _ACTION_KINDS and _ACTION_KINDS[name] != kind:
        raise ValueError(f"controller {name!r} returns {_ACTION_KINDS[name]} actions but this "
                         f"scenario takes {kind} ones; choose one of {controller_names(kind)}")
    unknown = unknown_settings(name, settings)
    if unknown:
        raise ValueError(f"controller {name!r} has no setting(s) {unknown}; "
                         f"it takes {controller_settings(name)}")
    gen = generator if generator is not None else torch.Generator().manual_seed(0)
    return factory(scenario, generator=gen, **settings)


def resolve_dynamics(dynamics: str | Path | DynamicsModel, robot: Robot,
                     control_dt: float | None = None) -> DynamicsModel:
    """A loaded model, or the model at a checkpoint path (checked against `robot` and,
    given the scenario's control period `control_dt` [s], against the period it predicts)."""
    if not isinstance(dynamics, DynamicsModel):
        if not dynamics:
            raise ValueError("this controller needs dynamics=: a learned-dynamics checkpoint "
                             f"(checkpoints/dynamics_{robot.name}.pt) or a DynamicsModel")
        dynamics = load_dynamics(dynamics, robot=robot.name)[0]
    period = getattr(dynamics, "control_dt", None)
    if control_dt is not None and period is not None and abs(period - control_dt) > 1e-9:
        raise ValueError(f"the learned dynamics predict {period} s ahead but the scenario's "
                         f"control period is {control_dt} s; fit them at that period "
                         f"(python -m experiments.fit_dynamics --robot {robot.name} "
                         f"--control-dt {control_dt})")
    return dynamics


def scenario_control_dt(scenario) -> float | None:
    """The scenario's control period [s], where it has one."""
    config = getattr(scenario, "config", None)
    return getattr(config, "control_dt", None)


def resolve_barrier(barrier, robot: Robot, history_len: int | None = None):
    """A loaded barrier (SNCBF or ensemble), or the one at comma-separated paths."""
    if isinstance(barrier, torch.nn.Module):
        return barrier
    if not barrier:
        raise ValueError("this controller needs barrier=: an SN-CBF checkpoint (or "
                         "comma-separated checkpoints for an ensemble) or a loaded model")
    return load_barrier(barrier, robot=robot.name, history_len=history_len)


# -- candidates ----------------------------------------------------------------------
def uniform_actions(robot: Robot, shape: tuple[int, ...], gen: torch.Generator) -> torch.Tensor:
    """(*shape, m) float32 actions uniform over the robot's action box."""
    lo = torch.as_tensor(robot.action_low, dtype=torch.float32)
    hi = torch.as_tensor(robot.action_high, dtype=torch.float32)
    return lo + (hi - lo) * torch.rand(*shape, len(lo), generator=gen)


def sample_candidates(robot: Robot, n: int, previous: np.ndarray, state: np.ndarray,
                      gen: torch.Generator) -> torch.Tensor:
    """(n, m) float32: n - 2 uniform actions, then the previous action, then the stop action."""
    if n < 3:
        raise ValueError(f"candidates must be >= 3 (random ones + previous + stop), got {n}")
    fixed = torch.as_tensor(np.stack([previous, robot.stop_action(state)]), dtype=torch.float32)
    return torch.cat([uniform_actions(robot, (n - 2,), gen), fixed])


def to_action(robot: Robot, candidate: torch.Tensor) -> np.ndarray:
    """A float32 candidate as a float64 action; float32 sampling can round a hair past
    the bounds, so this clips by at most that rounding."""
    return np.clip(candidate.double().numpy(), robot.action_low, robot.action_high)


# -- scoring -------------------------------------------------------------------------
def pairwise_barrier(barrier, next_states: torch.Tensor, histories: torch.Tensor,
                     ref: torch.Tensor) -> torch.Tensor:
    """B of every (candidate, obstacle) pair, through the factored head.

    next_states (C, A, n): A candidate states per case; histories (C, P, k, 4): P world-
    frame obstacle histories per case; ref (C, 3): the pose both are expressed in (the
    pose where the histories were observed). Each history is encoded once, each
    candidate once. Returns (C, A, P)."""
    C, A, n = next_states.shape
    P = histories.shape[1]
    ego = barrier.encode_ego(next_states.reshape(C * A, n),
                             ref[:, None].expand(C, A, 3).reshape(C * A, 3)).reshape(C, A, -1)
    hist = barrier.encode_history(histories.reshape(C * P, *histories.shape[2:]),
                                  ref[:, None].expand(C, P, 3).reshape(C * P, 3)).reshape(C, P, -1)
    return barrier.head_from(ego[:, :, None], hist[:, None])


def sensed(histories: np.ndarray, position: np.ndarray, sensing_radius: float) -> np.ndarray:
    """(N,) bool: the obstacles whose last position in histories (N, k, 4) lies within
    `sensing_radius` [m] of `position` (2,): what a barrier controller senses."""
    return np.sum((histories[:, -1, :2] - position[:2]) ** 2, axis=1) <= sensing_radius ** 2


def sensed_barrier(barrier, states: torch.Tensor, current: np.ndarray, histories: np.ndarray,
                   sensing_radius: float) -> torch.Tensor | None:
    """(A, P) unclipped B of robot states (A, n) against each obstacle sensed from the
    current state (n,), or None when none is: histories (N, k, 4) world frame, scored in
    the current pose's frame. A pooled barrier (B-MA-CBF) scores the set of the nearest
    sensed obstacles once (P = 1)."""
    near = sensed(histories, current, sensing_radius)
    if not near.any():
        return None
    x = torch.as_tensor(current, dtype=torch.float32)
    if getattr(barrier, "pooled", False):  # B-MA-CBF: one factor for the sensed set
        nearest = neighbour_set(histories[:, -1], current[:2], sensing_radius,
                                barrier.config.neighbours)
        h = torch.as_tensor(nearest[None], dtype=torch.float32)
    else:
        h = torch.as_tensor(histories[near], dtype=torch.float32)
    return pairwise_barrier(barrier, states[None], h[None], x[None, :3])[0]


@torch.no_grad()
def aggregated_barrier(barrier, states: torch.Tensor, current: np.ndarray, histories: np.ndarray,
                       sensing_radius: float, b_clip: float) -> torch.Tensor:
    """(A,) aggregated barrier of robot states (A, n) against the obstacles sensed from
    the current state (`sensed_barrier`); obstacles farther than `sensing_radius` [m]
    count as factor 1."""
    b = sensed_barrier(barrier, states, current, histories, sensing_radius)
    return torch.ones(len(states)) if b is None else aggregate(b, b_clip)


@torch.no_grad()
def least_barrier(barrier, states: torch.Tensor, current: np.ndarray, histories: np.ndarray,
                  sensing_radius: float) -> torch.Tensor:
    """(A,) the smallest unclipped B over the sensed obstacles (+inf when none is)."""
    b = sensed_barrier(barrier, states, current, histories, sensing_radius)
    return torch.full((len(states),), torch.inf) if b is None else b.min(dim=1).values


@torch.no_grad()
def score_candidates(dynamics: DynamicsModel, barrier, state: np.ndarray,
                     histories: np.ndarray, actions: torch.Tensor, sensing_radius: float,
                     b_clip: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(predicted next states (A, n), aggregated barrier (A,)) for candidate actions.

    state (n,); histories (N, k, 4) world frame; see `aggregated_barrier`."""
    nxt = dynamics.predict(torch.as_tensor(state, dtype=torch.float32), actions)
    return nxt, aggregated_barrier(barrier, nxt, state, histories, sensing_radius, b_clip)


# -- episode outcome -----------------------------------------------------------------
def classify(info: StepInfo, decision: Decision) -> str | None:
    """The episode's outcome after this step, or None to go on. Failures win over goal."""
    if info.collision:
        return "collision"
    if not info.upright:
        return "flipped"
    if info.off_road:
        return "off_road"
    if not decision.feasible:
        return "control_failure"
    if info.goal_reached:
        return "goal"
    if info.timeout:
        return "timeout"
    return None
