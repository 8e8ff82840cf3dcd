"""The simulator: a differential-drive robot with an RGB-D camera in a textured room.

``load_sim_config`` reads a TOML file, ``simulate`` writes TUM RGB-D trial folders
that ``vo-eval run`` reads (see :mod:`vo_eval.sim.simulate` for the layout).
"""

from vo_eval.sim.config import SimConfig, load_sim_config
from vo_eval.sim.simulate import SimulationResult, simulate

__all__ = ["SimConfig", "SimulationResult", "load_sim_config", "simulate"]
