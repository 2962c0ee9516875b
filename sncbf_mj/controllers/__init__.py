"""Controllers behind one protocol, built by name: `make_controller(name, scenario, **settings)`.

Importing this package registers every controller module below.
"""
from sncbf_mj.controllers import (gradient_pfm, highway_baselines, highway_sncbf,  # noqa: F401
                                  nominal, orca_robot, potential_field, ppo_policy,
                                  privileged_planner, sampling_mpc, sampling_pfm,
                                  sncbf)  # (importing registers them)
from sncbf_mj.controllers.base import (Controller, Decision, controller_names, controller_settings,
                                       make_controller, register_controller)

__all__ = ["Controller", "Decision", "controller_names", "controller_settings",
           "make_controller", "register_controller"]
