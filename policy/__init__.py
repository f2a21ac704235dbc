"""Zone-level decision making: the grinding MDP, its tasks, and the decision makers."""

from policy.env import BatchedZoneEnv, ZoneEnv, ZoneEnvConfig, default_config
from policy.reward import RewardConfig
from policy.tasks import Task, load_tasks, test_tasks, training_tasks

__all__ = [
    "BatchedZoneEnv",
    "RewardConfig",
    "Task",
    "ZoneEnv",
    "ZoneEnvConfig",
    "default_config",
    "load_tasks",
    "test_tasks",
    "training_tasks",
]
