"""The MuJoCo backend: every built-in task as B copies in one ``mujoco.batch.Batch``.

- ``base.py``: :class:`MujocoSimulator`, stepping, resets from the original code, divergence;
- ``dm_tasks.py``: the dm-control suite tasks (dm-control's stepping semantics);
- ``gym_tasks.py``: Ant-v5 and Humanoid-v5 (Gymnasium's semantics, ``cfrc_ext`` included);
- ``novel.py``: the novel tasks' success counters.

A task names its backend class in ``TaskSpec.batched`` as ``"module:Class"``, so that importing
``envs`` does not import MuJoCo; :func:`envs.make_simulator` builds it.
"""
