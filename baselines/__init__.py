"""RL baselines for uav-pursuit-env, run from the repository root (not installed: the name
``baselines`` is taken on PyPI by an unrelated package).

* :mod:`baselines.sb3` -- building, saving and loading parameter-shared Stable-Baselines3 PPO / SAC
  policies for the env, and :class:`baselines.sb3.SB3Policy`, a wrapper with the scripted policy's
  ``act(observations) -> actions`` signature.
* :mod:`baselines.policy` -- :class:`~baselines.policy.BatchPolicy`, the ``act(observations)`` every
  baseline policy derives from its ``act_batch``.
* :mod:`baselines.evaluate` -- ``python -m baselines.evaluate``: policies side by side on fixed
  held-out seeds (table, plots, video).

``train.py`` at the repository root trains and evaluates them.
"""
