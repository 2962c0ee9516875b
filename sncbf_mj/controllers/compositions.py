"""Named SN-CBF compositions (a barrier filter over a nominal), and their settings.

    config = composition("deployed")                  # an SNCBFConfig
    ablation = planner_alone(config)                  # the same planner, no barrier
    config = with_overrides(config, {"filter": {"tier": "paper"}})
    settings = non_default(config)                    # nested dict: job keys, checkpoints
    config_from_dict(settings) == config

The compositions (how each was chosen is in docs/, not here):
  paper      the paper's controller (Sec. VI): admitted iff B_agg(x') > 0, the admitted
             candidate whose x' is nearest the goal, a control failure when nothing is
             admitted. No planner terms.
  deployed   the one composition every crowd benchmark deploys (the hardware twin, the
             density study, CrowdNav, the baselines, on-policy training): the filter
             prefers B_agg(x') >= 0.5 and escapes (applies the least unsafe candidate)
             when nothing is feasible; the planner adds a safety weight, an
             anticipating repulsion along each candidate held for 1 s, goal-approach
             plans within 1.5 m of the goal (for at most 64 admitted candidates), and
             (for acceleration-commanded robots) a 1 s goal look-ahead. No route field: docs/compositions.md has the choice.

Over a proposing nominal (the goal-seeker, a PPO policy: `controllers.planner.
ProposalNominal`) a composition's filter is used and its planner is not.
"""
from __future__ import annotations

import dataclasses

from sncbf_mj.common.settings import non_default, with_overrides
from sncbf_mj.controllers.barrier_filter import FilterConfig
from sncbf_mj.controllers.planner import ApproachConfig, PlannerConfig, RepulsionConfig
from sncbf_mj.controllers.route_field import RouteFieldConfig
from sncbf_mj.controllers.sncbf import SNCBFConfig

PAPER = SNCBFConfig()

DEPLOYED = SNCBFConfig(
    filter=FilterConfig(tier="margin", margin=0.5, fallback="escape"),
    planner=PlannerConfig(
        goal_lookahead=1.0, safety_weight=2.0,
        repulsion=RepulsionConfig(eta=0.05, horizon=1.0, held_action=True, influence=0.5,
                                  goal_fade=2.0),
        approach=ApproachConfig(radius=1.5, hold=0.5, horizon=2.5, candidates=64)))

COMPOSITIONS: dict[str, SNCBFConfig] = {"paper": PAPER, "deployed": DEPLOYED}

ROW_LEGEND = ("sncbf: SN-CBF filter over the deployed planner; planner_alone: that planner "
              "with no barrier (B = 1 for every candidate); sncbf_paper: the paper's "
              "controller (the filter over the goal-distance ranking)")
"""What the SN-CBF rows of every study's table are."""


def composition(name: str, setting: str = "composition") -> SNCBFConfig:
    """The composition `name`; an unknown one is a ValueError naming `setting`."""
    if name not in COMPOSITIONS:
        raise ValueError(f"{setting} {name!r}: not an SN-CBF composition; choose one of "
                         f"{sorted(COMPOSITIONS)} (controllers.compositions)")
    return COMPOSITIONS[name]


def resolve(config: SNCBFConfig | str | dict) -> SNCBFConfig:
    """An SNCBFConfig from itself, a composition name, or a non_default() dict."""
    if isinstance(config, SNCBFConfig):
        return config
    if isinstance(config, str):
        return composition(config)
    if isinstance(config, dict):
        return config_from_dict(config)
    raise TypeError(f"an SN-CBF config is an SNCBFConfig, a composition name or a dict, "
                    f"got {type(config).__name__}")


def parse_overrides(text: str, setting: str = "--overrides") -> dict:
    """JSON overrides (nested SNCBFConfig fields) as a dict; bad JSON is a ValueError
    naming `setting`."""
    import json
    try:
        changes = json.loads(text) if text else {}
    except json.JSONDecodeError as exc:
        raise ValueError(f"{setting} is not JSON ({exc}); give e.g. "
                         '\'{"filter": {"margin": 0.4}}\'') from None
    if not isinstance(changes, dict):
        raise ValueError(f"{setting} must be a JSON object of SNCBFConfig fields, got {text!r}")
    return changes


def composed(name: str, overrides: str, setting: str = "--overrides") -> SNCBFConfig:
    """The composition `name` (COMPOSITIONS; an unknown one names --composition) with the
    JSON `overrides` applied (an unknown field names `setting`)."""
    return with_overrides(composition(name, "--composition"), parse_overrides(overrides, setting),
                          setting)


def deployed_with(overrides: str, setting: str = "--overrides") -> SNCBFConfig:
    """DEPLOYED with the JSON `overrides` applied (an unknown field names `setting`)."""
    return composed("deployed", overrides, setting)


def planner_alone(config: SNCBFConfig) -> SNCBFConfig:
    """The same nominal with the barrier replaced by "every candidate is safe"."""
    return dataclasses.replace(config, filter=dataclasses.replace(config.filter, enabled=False))


def over_goal_ranking(config: SNCBFConfig) -> SNCBFConfig:
    """The same filter over the paper's ranking (the goal distance of x', no terms)."""
    return dataclasses.replace(config, planner=PlannerConfig())


def config_from_dict(settings: dict) -> SNCBFConfig:
    """The SNCBFConfig whose non_default() is `settings`."""
    return with_overrides(SNCBFConfig(), settings)


__all__ = ["PAPER", "DEPLOYED", "ROW_LEGEND", "COMPOSITIONS", "composition", "resolve",
           "composed", "deployed_with", "parse_overrides", "planner_alone", "over_goal_ranking", "non_default", "with_overrides",
           "config_from_dict", "RouteFieldConfig"]
