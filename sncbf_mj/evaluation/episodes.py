"""Running and counting evaluation episodes (paper Sec. VII setup).

An episode is a success only if the robot reaches its goal within the time limit with
no collision (a MuJoCo contact) and no control failure (a step where the controller had
no feasible action). It ends at the first of: goal, collision, control failure, timeout.
The paper's "collision rate" is failed episodes / all episodes.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

from sncbf_mj.controllers.base import Controller, Decision, classify  # noqa: F401 (re-export)
from sncbf_mj.scenarios.base import Observation, Scenario, StepInfo


@dataclass
class EpisodeResult:
    seed: int
    success: bool
    outcome: str
    """'goal', 'collision', 'flipped', 'off_road', 'control_failure' or 'timeout'."""
    time: float
    """[s] when the episode ended."""
    time_to_goal: float
    """[s] nan unless the goal was reached."""
    min_separation: float
    """[m] smallest geometric clearance between the robot and an obstacle over the
    episode (StepInfo.clearance; negative: they overlapped)."""
    steps: int
    mean_sensed: float = float("nan")
    """Mean over steps of the obstacles within `sensing_radius` of the robot (nan when
    run_episode was given none)."""
    barrier_decisions: int = 0
    """Decisions of a barrier filter (Decision.kept not None)."""
    positive_states: int = 0
    """Of those, decisions taken at a state the previous decision predicted B_agg > 0 for
    (the candidate it applied)."""
    kept_positive: int = 0
    """Of those, decisions where some candidate kept B_agg > 0 at the next step."""
    empty_feasible: int = 0
    """Barrier-filter decisions with no candidate of B_agg(x') > 0."""

    def row(self) -> dict:
        return asdict(self)


StepHook = Callable[[Scenario, Observation, StepInfo, Decision], None]


def run_episode(env: Scenario, controller: Controller, seed: int,
                on_step: StepHook | None = None,
                sensing_radius: float | None = None,
                rng: np.random.Generator | None = None) -> EpisodeResult:
    """One episode from env.reset(seed) (or env.reset(rng=rng), the episode's own
    generator, when given; `seed` is then only recorded); `sensing_radius` [m]: also
    count the obstacles within it of the robot at each decision (EpisodeResult.mean_sensed)."""
    obs = env.reset(seed=seed) if rng is None else env.reset(seed=seed, rng=rng)
    controller.reset(obs.ego)
    min_sep, steps, sensed = np.inf, 0, 0
    fi = np.zeros(4, dtype=int)  # barrier decisions, positive states, kept from them, empty
    previous = None
    while True:
        if sensing_radius is not None and len(obs.obstacles_world):
            gap = obs.obstacles_world[:, -1, :2] - env.robot.position(obs.ego)
            sensed += int(np.count_nonzero(np.sum(gap * gap, axis=1) <= sensing_radius ** 2))
        decision = controller.decide(obs)
        if decision.kept is not None:
            positive = previous is not None and previous.barrier > 0
            fi += (1, positive, positive and decision.kept, not decision.kept)
            previous = decision
        obs, info = env.step(decision.action)
        steps += 1
        min_sep = min(min_sep, info.clearance)
        if on_step is not None:
            on_step(env, obs, info, decision)
        outcome = classify(info, decision)
        if outcome is not None:
            break
    return EpisodeResult(seed, outcome == "goal", outcome, info.time,
                         info.time if outcome == "goal" else float("nan"), float(min_sep), steps,
                         sensed / steps if sensing_radius is not None else float("nan"),
                         *map(int, fi))


def summarise(results: list[EpisodeResult]) -> dict:
    n = len(results)
    count = lambda o: sum(r.outcome == o for r in results)
    ttg = [r.time_to_goal for r in results if r.success]
    return {"episodes": n, "failure_rate": 1 - sum(r.success for r in results) / max(n, 1),
            "collisions": count("collision"), "control_failures": count("control_failure"),
            "timeouts": count("timeout"), "flips": count("flipped"), "successes": count("goal"),
            "time_to_goal_mean_s": float(np.mean(ttg)) if ttg else float("nan"),
            "min_separation_mean_m": float(np.mean([r.min_separation for r in results])) if n else float("nan"),
            **forward_invariance(results)}


def forward_invariance(results: list[EpisodeResult]) -> dict:
    """The learned set's measured forward invariance: of the barrier filter's decisions at
    states that the previous decision predicted B_agg > 0 for, the fraction where some
    candidate keeps B_agg > 0 at the next step (the prediction, the pedestrians' motion
    and the set's shape together); and its empty feasible sets per 100 decisions. nan
    for controllers without a barrier filter."""
    positive = sum(r.positive_states for r in results)
    decisions = sum(r.barrier_decisions for r in results)
    return {"forward_invariance": sum(r.kept_positive for r in results) / positive
            if positive else float("nan"),
            "empty_per_100": 100.0 * sum(r.empty_feasible for r in results) / decisions
            if decisions else float("nan")}
