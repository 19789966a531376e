"""Gymnasium environments for learning sampling and leadership policies (``docs/gym.md``).

Importing this package registers:

- ``carrynet/SamplingPeriod-v0`` (:class:`SamplingPeriodEnv`): the action is the next
  sampling period, one step per controller update; ``gymnasium.make_vec(...,
  vectorization_mode="vector_entry_point")`` gives :class:`SamplingPeriodVecEnv`, a batched
  compiled form for the communication-only mode, :class:`PlantVecEnv` (one thread per core
  over compiled steps) with the plant, and :class:`ParallelVecEnv` (one process per core)
  for the rest (ns-3, a dynamic leadership policy without the plant, ``workers=...``);
- ``carrynet/Leadership-v0`` (:class:`LeadershipEnv`): the action is the leader of the next
  rotation epoch (batched: :class:`ParallelVecEnv`).

Needs the optional extra: ``pip install -e ".[gym]"``.
"""

from gymnasium.envs.registration import register, registry

from carrynet.gym.baselines import FfpiPolicy
from carrynet.gym.batched import SamplingPeriodVecEnv
from carrynet.gym.leadership_env import LeadershipEnv
from carrynet.gym.options import SAMPLING_WEIGHTS, sampling_options
from carrynet.gym.parallel import ParallelVecEnv
from carrynet.gym.plant_batched import PlantVecEnv
from carrynet.gym.sampling_env import SamplingPeriodEnv, observation_names

SAMPLING_ID = "carrynet/SamplingPeriod-v0"
LEADERSHIP_ID = "carrynet/Leadership-v0"

if SAMPLING_ID not in registry:
    register(
        id=SAMPLING_ID,
        entry_point="carrynet.gym.sampling_env:SamplingPeriodEnv",
        vector_entry_point="carrynet.gym.parallel:sampling_vec",
    )
if LEADERSHIP_ID not in registry:
    register(
        id=LEADERSHIP_ID,
        entry_point="carrynet.gym.leadership_env:LeadershipEnv",
        vector_entry_point="carrynet.gym.parallel:leadership_vec",
    )

__all__ = [
    "LEADERSHIP_ID",
    "SAMPLING_ID",
    "SAMPLING_WEIGHTS",
    "FfpiPolicy",
    "LeadershipEnv",
    "ParallelVecEnv",
    "PlantVecEnv",
    "SamplingPeriodEnv",
    "SamplingPeriodVecEnv",
    "observation_names",
    "sampling_options",
]
