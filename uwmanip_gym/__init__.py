"""uwmanip-gym: a Gymnasium benchmark of the 3-DOF underwater manipulator of Venkatesan, Mohan & Kim (2014).

``import uwmanip_gym`` registers ``UWManip-Position-v0`` (Table III) and ``UWManip-Track-v0`` (Table IV).
"""

from gymnasium.envs.registration import register

from uwmanip_gym.disturbances import PROFILES, DisturbanceConfig
from uwmanip_gym.model import ArmModel
from uwmanip_gym.observation import ObsLayout, unpack_obs
from uwmanip_gym.params import ArmParams
from uwmanip_gym.tasks import PAPER_POSITIONING, PathTask, SetpointTask, paper_path

__all__ = ["ENV_IDS", "PAPER_POSITIONING", "PROFILES", "ArmModel", "ArmParams", "DisturbanceConfig", "ObsLayout",
           "PathTask", "SetpointTask", "paper_path", "unpack_obs"]
__version__ = "0.1.0"

ENV_IDS = ("UWManip-Position-v0", "UWManip-Track-v0")

register(id="UWManip-Position-v0", entry_point="uwmanip_gym.envs:UWManipEnv", kwargs={"task": "position"},
         max_episode_steps=500)
register(id="UWManip-Track-v0", entry_point="uwmanip_gym.envs:UWManipEnv", kwargs={"task": "track"},
         max_episode_steps=700)
