"""The recording simulator: a realistic run folder and its ground truth from a YAML config.

Usage::

    from trackcal.simulate import load_config, simulate, write_simulation
    simulation = simulate(load_config("data/lines/alicante-l1/config.yaml"))
    write_simulation(simulation, "out/sim")      # out/sim/run/ and out/sim/truth/

or ``trackcal simulate CONFIG.yaml --out DIR [--seed S] [--overwrite]``.

Modules: :mod:`~trackcal.simulate.config` (schema, documented there with
units), :mod:`~trackcal.simulate.alignment` (straights, clothoids, arcs),
:mod:`~trackcal.simulate.track` (rail profiles, defects, stiffness),
:mod:`~trackcal.simulate.motion` (speed profile), :mod:`~trackcal.simulate.vehicle`
(time-domain quarter-bogie and bogie), :mod:`~trackcal.simulate.sensor`
(accelerometer and acquisition), :mod:`~trackcal.simulate.gps`,
:mod:`~trackcal.simulate.trolley`, :mod:`~trackcal.simulate.runner`.
The physics they use lives in :mod:`trackcal.model.irregularity`, :mod:`trackcal.model.bogie`,
:mod:`trackcal.model.lti` and :mod:`trackcal.model.vehicle`.
"""

from trackcal.simulate.config import SimulationConfig, apply_overrides, load_config, parse_config
from trackcal.simulate.runner import Simulation, simulate, write_simulation

__all__ = [
    "SimulationConfig",
    "load_config",
    "parse_config",
    "apply_overrides",
    "Simulation",
    "simulate",
    "write_simulation",
]
