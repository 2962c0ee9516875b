"""Controllers behind one protocol, built by name: `make_controller(name, scenario, **settings)`.

Importing this package registers every controller module below.
"""
from sncbf_mj.controllers import nominal, potential_field, sampling_pfm, sncbf  # noqa: F401  (register)
from sncbf_mj.controllers.base import (Controller, Decision, controller_names, controller_settings,
                                       make_controller, register_controller)

__all__ = ["Controller", "Decision", "controller_names", "controller_settings",
           "make_controller", "register_controller"]
