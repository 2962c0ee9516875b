"""A trained PPO policy as a controller, alone ("ppo") or as SN-CBF's nominal ("sncbf_ppo").

    ctrl = make_controller("ppo", env, policy="checkpoints/ppo_car_crossing_p6.zip")
    ctrl = make_controller("sncbf_ppo", env, policy=..., dynamics=..., barrier=...)

The checkpoint is stable-baselines3's PPO zip with an `sncbf_mj.json` member
(`training.ppo.save_ppo`): the robot it drives and the observation it was trained on
(`scenarios.rl_interface.RLInterface`: nearest pedestrians, history). The policy acts
deterministically (its mean action, which SB3 clips to [-1, 1]).

"sncbf_ppo" is the SN-CBF filter with PPO as the nominal (Fig. 6, plot 2;
`controllers.planner.ProposalNominal`): the PPO action joins the sampled candidates, and
among those the filter admits the controller applies the one nearest the PPO action in
normalised action space, so an admitted PPO action is applied unchanged.
"""
from __future__ import annotations

import json
import zipfile
from functools import lru_cache
from pathlib import Path

import numpy as np

from sncbf_mj.controllers.base import Decision, register_controller
from sncbf_mj.controllers.planner import ProposalNominal
from sncbf_mj.controllers.sncbf import SNCBFConfig, SNCBFController, build_sncbf
from sncbf_mj.scenarios.base import Observation
from sncbf_mj.scenarios.rl_interface import RLInterface

PPO_FORMAT = "sncbf_mj.ppo/1"
METADATA_MEMBER = "sncbf_mj.json"
NORMALISATION_MEMBER = "observation_normalisation.json"
"""Per standardised observation key: the running mean and variance the policy was
trained with; the policy sees (obs - mean) / sqrt(var + epsilon); other keys as they are."""


def ppo_metadata(path: str | Path, robot: str | None = None) -> dict:
    """A checkpoint's metadata member (with its observation normalisation), checked for
    its format and, given `robot`, against that robot."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"no PPO checkpoint at {p}; train one with "
                         f"`python -m experiments.train_ppo --robot {robot or 'car'}`")
    with zipfile.ZipFile(p) as z:
        if METADATA_MEMBER not in z.namelist():
            raise ValueError(f"{p} is an SB3 zip without {METADATA_MEMBER}: save it with "
                             "sncbf_mj.training.ppo.save_ppo so that its robot and "
                             "observation settings travel with it")
        meta = json.loads(z.read(METADATA_MEMBER))
        meta["normalisation"] = (json.loads(z.read(NORMALISATION_MEMBER))
                                 if NORMALISATION_MEMBER in z.namelist() else None)
    if meta.get("format") != PPO_FORMAT:
        raise ValueError(f"{p}: format {meta.get('format')!r}, expected {PPO_FORMAT!r}")
    if robot is not None and meta["robot"] != robot:
        raise ValueError(f"{p} drives the {meta['robot']!r} robot, not {robot!r}")
    return meta


@lru_cache(maxsize=8)
def load_ppo(path: str, robot: str):
    """(SB3 PPO model, metadata dict) from a checkpoint; checked against `robot`."""
    from stable_baselines3 import PPO
    meta = ppo_metadata(path, robot)
    return PPO.load(Path(path), device="cpu"), meta


class PPOPolicy:
    """A loaded PPO checkpoint for one scenario: observation in, normalised action out."""

    def __init__(self, scenario, path: str | Path):
        self.model, self.meta = load_ppo(str(path), scenario.robot.name)
        self.interface = RLInterface(scenario.robot, self.meta["nearest"], self.meta["history"],
                                     self.meta["sensing_radius"],
                                     approach_features=self.meta.get("approach_features", False))
        self.n_movers = scenario.n_movers
        self._pedestrian_shape = self.model.observation_space["pedestrians"].shape

    def normalised_action(self, obs: Observation) -> np.ndarray:
        """(action_dim,) in [-1, 1]."""
        o = self.interface.observation(obs, self.n_movers)
        norm = self.meta["normalisation"]
        if norm is not None:
            o = {k: ((v - np.asarray(norm[k]["mean"])) / np.sqrt(np.asarray(norm[k]["var"])
                                                                   + norm["epsilon"])).astype(np.float32)
                 if k in norm else v for k, v in o.items()}
        # a policy saved with the (nearest, history, 4) pedestrian box reads the same
        # numbers: both shapes flatten to one row-major vector
        o["pedestrians"] = o["pedestrians"].reshape(self._pedestrian_shape)
        a, _ = self.model.predict(o, deterministic=True)
        return np.asarray(a, dtype=np.float64)


class PPOController:
    def __init__(self, policy: PPOPolicy):
        self.policy = policy

    def reset(self, state: np.ndarray) -> None:
        pass

    def decide(self, obs: Observation) -> Decision:
        a = self.policy.interface.to_robot_action(self.policy.normalised_action(obs))
        return Decision(a, True, 1, float("nan"))


@register_controller("ppo")
def _make_ppo(scenario, *, generator, policy="") -> PPOController:
    """PPO alone: policy is a checkpoint from `python -m experiments.train_ppo`."""
    return PPOController(PPOPolicy(scenario, policy))


@register_controller("sncbf_ppo")
def _make_sncbf_ppo(scenario, *, generator, policy="", dynamics="", barrier="",
                    config: SNCBFConfig | str = "deployed") -> SNCBFController:
    """The SN-CBF filter of `config` (an SNCBFConfig or a composition name; its planner is
    unused) over the PPO checkpoint `policy` as the nominal."""
    from sncbf_mj.controllers.compositions import resolve
    ppo = PPOPolicy(scenario, policy)
    nominal = ProposalNominal(scenario.robot, lambda obs: ppo.interface.to_robot_action(
        ppo.normalised_action(obs)))
    return build_sncbf(scenario, generator, dynamics, barrier, resolve(config), nominal)
