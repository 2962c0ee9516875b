"""When did a failure become certain? Replays a failed episode and asks the privileged
planner, from each saved world state, whether any plan still escapes.

For a failed episode of T steps, the last escapable step t* is the latest t whose world
state (before the controller's t-th decision) has a contact-free plan over the
planner's horizon. A failure with some t* is one the controller walked into ("let in":
at t* an escape existed and its later decisions lost it); one with none was trapped
from the start. Episodes replay exactly: same reset seed, same controller seed.
"""
from __future__ import annotations

from sncbf_mj.controllers.privileged_planner import PlannerConfig, PrivilegedPlanner
from sncbf_mj.evaluation.runner import episode_seed
from sncbf_mj.evaluation.specs import ControllerSpec, ScenarioSpec


def replay_episode(scenario: ScenarioSpec, controller: ControllerSpec, seed: int, episode: int):
    """(env, the controller, world states before each decision, the observation of the
    last decision, outcome) of one episode, replayed exactly."""
    from sncbf_mj.evaluation.episodes import classify
    env = scenario.make(controller.history_len(scenario.robot))
    s = episode_seed(seed, episode)
    ctrl = controller.build(env, s)
    obs = env.reset(seed=s)
    ctrl.reset(obs.ego)
    worlds = []
    while True:
        worlds.append(env.get_world_state())
        decision = ctrl.decide(obs)
        last, (obs, info) = obs, env.step(decision.action)
        outcome = classify(info, decision)
        if outcome is not None:
            return env, ctrl, worlds, last, outcome


def replay_worlds(scenario: ScenarioSpec, controller: ControllerSpec, seed: int, episode: int):
    """(env, world states before each decision, outcome) of one episode, replayed exactly."""
    env, _, worlds, _, outcome = replay_episode(scenario, controller, seed, episode)
    return env, worlds, outcome


def last_escapable_step(scenario: ScenarioSpec, controller: ControllerSpec, seed: int,
                        episode: int, config: PlannerConfig = PlannerConfig()) -> dict:
    """{'outcome', 'steps', 'last_escapable_step' (None: trapped from the start),
    'steps_before_end'} for one episode, searching backwards from its end."""
    env, worlds, outcome = replay_worlds(scenario, controller, seed, episode)
    planner = PrivilegedPlanner(env, config)
    last = None
    for t in range(len(worlds) - 1, -1, -1):
        env.set_world_state(worlds[t])
        if planner.can_escape():
            last = t
            break
    return {"outcome": outcome, "steps": len(worlds), "last_escapable_step": last,
            "steps_before_end": None if last is None else len(worlds) - 1 - last}


def analyse_failures(scenario: ScenarioSpec, controller: ControllerSpec, rows: list[dict],
                     config: PlannerConfig = PlannerConfig()) -> dict:
    """Every failed episode of `controller` in `rows`: let in or trapped, and when."""
    found = []
    for r in rows:
        if r["controller"] == controller.row_name and not r["success"]:
            found.append({"seed": r["seed"], "episode": r["episode"],
                          **last_escapable_step(scenario, controller, r["seed"], r["episode"], config)})
    let_in = [f for f in found if f["last_escapable_step"] is not None]
    return {"controller": controller.row_name, "failures": len(found), "let_in": len(let_in),
            "trapped_from_start": len(found) - len(let_in),
            "let_in_within_0_5_s": sum(f["steps_before_end"] <= 5 for f in let_in),
            "episodes": found}
