"""The recording simulator: a realistic run folder and its ground truth from a YAML config.

Usage::

    from trackcal.simulate import load_config, simulate, write_simulation
    simulation = simulate(load_config("data/lines/alicante-l1/config.yaml"))
    write_simulation(simulation, "out/sim")      # out/sim/run/ and out/sim/truth/

or ``trackcal simulate CONFIG.yaml --out DIR [--seed S] [--overwrite]``.

Several runs of one line (other days, GPS errors, speeds, both directions
of travel) come from a config with a ``campaign`` section::

    from trackcal.simulate import simulate_campaign
    runs = simulate_campaign(load_config("campaign.yaml"), "out/campaign")
    # runs[i].run_dir, runs[i].truth.delay_s, runs[i].truth.milepost_m, ...

(:mod:`~trackcal.simulate.campaign` documents what each run's truth holds).

Modules: :mod:`~trackcal.simulate.config` (schema, documented there with
units), :mod:`~trackcal.simulate.alignment` (straights, clothoids, arcs),
:mod:`~trackcal.simulate.track` (rail profiles, defects, stiffness),
:mod:`~trackcal.simulate.motion` (speed profile), :mod:`~trackcal.simulate.vehicle`
(time-domain quarter-bogie and bogie), :mod:`~trackcal.simulate.sensor`
(accelerometer and acquisition), :mod:`~trackcal.simulate.gps`,
:mod:`~trackcal.simulate.trolley`, :mod:`~trackcal.simulate.runner`,
:mod:`~trackcal.simulate.campaign`.
The physics they use lives in :mod:`trackcal.model.irregularity`, :mod:`trackcal.model.bogie`,
:mod:`trackcal.model.lti` and :mod:`trackcal.model.vehicle`.
"""

from trackcal.io.shipped import LINES_DIR
from trackcal.simulate.config import SimulationConfig, apply_overrides, load_config, parse_config
from trackcal.simulate.runner import Simulation, simulate, system_delay, write_simulation
from trackcal.simulate.campaign import CampaignRunOutput, CampaignTruth, campaign_configs, simulate_campaign

__all__ = [
    "SimulationConfig",
    "load_config",
    "parse_config",
    "apply_overrides",
    "Simulation",
    "simulate",
    "write_simulation",
    "system_delay",
    "simulate_campaign",
    "campaign_configs",
    "CampaignRunOutput",
    "CampaignTruth",
    "default_line_config",
]


def default_line_config():
    """Path of the embedded default line's config (Alicante line 1, 37+642 to 40+038)."""
    return LINES_DIR / "alicante-l1" / "config.yaml"
