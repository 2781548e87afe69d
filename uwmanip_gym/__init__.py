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

for _id, _task, _steps in (("UWManip-Position-v0", "position", 500), ("UWManip-Track-v0", "track", 700)):
    register(id=_id, entry_point="uwmanip_gym.envs:UWManipEnv",
             vector_entry_point="uwmanip_gym.envs:UWManipVectorEnv", kwargs={"task": _task},
             max_episode_steps=_steps)
