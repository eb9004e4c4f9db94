"""MiniTouch: four Franka Panda manipulation tasks with vision and touch, on PyBullet, with the Gymnasium API.

``import minitouch_envs`` registers the ids in :data:`ENV_IDS`::

    import gymnasium as gym
    import minitouch_envs

    env = gym.make("MiniTouch/Pushing-v0")
    obs, info = env.reset(seed=0)
"""

from gymnasium.envs.registration import register

from minitouch_envs.env import MiniTouchEnv

__version__ = "0.1.0"

#: Episode length of every task (steps); ``gym.make`` truncates there.
MAX_EPISODE_STEPS = 200

_NAMES = {"playing": "Playing", "pushing": "Pushing", "opening": "Opening", "picking": "Picking"}
#: Tasks with an unseen-shapes variant: trained on 800 shapes, evaluated on the 200 others.
_UNSEEN = ("playing", "pushing", "picking")

#: Every registered id.
ENV_IDS: list[str] = []

for _task, _name in _NAMES.items():
    _variants = {"": {}}
    if _task in _UNSEEN:
        _variants.update({"Unseen": {"object_set": "train"}, "UnseenTest": {"object_set": "test"}})
    for _suffix, _extra in _variants.items():
        _id = f"MiniTouch/{_name}{_suffix}-v0"
        register(
            id=_id,
            entry_point="minitouch_envs.env:MiniTouchEnv",
            kwargs={"task": _task, **_extra},
            max_episode_steps=MAX_EPISODE_STEPS,
        )
        ENV_IDS.append(_id)

__all__ = ["ENV_IDS", "MAX_EPISODE_STEPS", "MiniTouchEnv", "__version__"]
