"""MiniTouch: four Franka Panda manipulation tasks with vision and touch, on PyBullet, with the Gymnasium API.

``import minitouch_envs`` registers the ids in :data:`ENV_IDS`::

    import gymnasium as gym
    import minitouch_envs

    env = gym.make("MiniTouch/Pushing-v1")
    obs, info = env.reset(seed=0)

Versions: ``-v1`` (use these) moves each action's end-effector target from the last target, so a zero action holds
the hand. ``-v0`` moves it from the hand's measured position, which drifts the hand 5-8 cm per 200 steps of zero
actions towards the task's centre; it is kept so that runs made with it (every result in ``results/archive/`` but the
``results/archive/downstream/*_v1*`` folders; each run's ``config.json`` names its id) can be reproduced. ``-v2`` is the
reference MiniTouch's benchmark (:mod:`minitouch_envs.tasks.v2`), and ``-v3`` the same with what the agent sees and
does as in the reference: the touch observed unclipped, the discretised fingers' sign and Pick-up's 100 shapes
(:mod:`minitouch_envs.tasks.v3`; ``-v2`` is kept so that its committed runs reproduce). ``MiniTouch/<Task>State-v2``
and ``-v3`` are those tasks with the scene as numbers in place of the camera (:class:`MiniTouchEnv`'s
``obs_mode="state"``).
"""

from gymnasium.envs.registration import register

try:
    from minitouch_envs.env import MiniTouchEnv
except ModuleNotFoundError as error:
    if (error.name or "").split(".")[0] not in ("pybullet", "pybullet_data", "pybullet_utils"):
        raise
    raise ImportError(
        "MiniTouch runs on PyBullet, which is not installed: install it with pip install 'sb3-toc[minitouch]' "
        "(or pip install pybullet); the sb3_toc plugin alone does not need it"
    ) from error

__version__ = "0.1.0"

#: Episode length of every task (steps); ``gym.make`` truncates there.
MAX_EPISODE_STEPS = 200

_NAMES = {"playing": "Playing", "pushing": "Pushing", "opening": "Opening", "picking": "Picking"}
#: Tasks with an unseen-shapes variant: trained on 800 shapes, evaluated on the 200 others.
_UNSEEN = ("playing", "pushing", "picking")

#: The keyword arguments of each id version: the controller of v0 and v1 (:class:`~minitouch_envs.robot.Panda`'s
#: ``controller``), and v2's and v3's world, the reference MiniTouch's (:mod:`minitouch_envs.tasks.v2`, ``.v3``).
VERSIONS = {
    "v0": {"controller": "measured"},
    "v1": {"controller": "target"},
    "v2": {"version": "v2"},
    "v3": {"version": "v3"},
}
#: The versions with state-observation ids (``MiniTouch/<Task>State-<version>``).
STATE_VERSIONS = ("v2", "v3")
#: Every registered id.
ENV_IDS: list[str] = []
#: The ids of the newest version (image observations).
LATEST_IDS: list[str] = []
#: The ids with state observations instead of the camera (``obs_mode="state"``), on v2 and v3:
#: ``MiniTouch/<Task>State-v2``, ``MiniTouch/<Task>State-v3``.
STATE_IDS: list[str] = []
_LATEST = list(VERSIONS)[-1]

for _task, _name in _NAMES.items():
    _variants = {"": {}}
    if _task in _UNSEEN:
        _variants.update({"Unseen": {"object_set": "train"}, "UnseenTest": {"object_set": "test"}})
    for _suffix, _extra in _variants.items():
        for _version, _kwargs in VERSIONS.items():
            _id = f"MiniTouch/{_name}{_suffix}-{_version}"
            register(
                id=_id,
                entry_point="minitouch_envs.env:MiniTouchEnv",
                kwargs={"task": _task, **_kwargs, **_extra},
                max_episode_steps=MAX_EPISODE_STEPS,
            )
            ENV_IDS.append(_id)
            if _version == _LATEST:
                LATEST_IDS.append(_id)
        for _version in STATE_VERSIONS:
            _state_id = f"MiniTouch/{_name}{_suffix}State-{_version}"
            register(
                id=_state_id,
                entry_point="minitouch_envs.env:MiniTouchEnv",
                kwargs={"task": _task, **VERSIONS[_version], **_extra, "obs_mode": "state"},
                max_episode_steps=MAX_EPISODE_STEPS,
            )
            ENV_IDS.append(_state_id)
            STATE_IDS.append(_state_id)

__all__ = [
    "ENV_IDS",
    "LATEST_IDS",
    "MAX_EPISODE_STEPS",
    "STATE_IDS",
    "STATE_VERSIONS",
    "VERSIONS",
    "MiniTouchEnv",
    "__version__",
]
