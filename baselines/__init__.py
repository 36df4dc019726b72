"""RL baselines for uav-pursuit-env, run from the repository root (not installed: the name
``baselines`` is taken on PyPI by an unrelated package).

* :mod:`baselines.learners` -- the registry of learners (one module per learning library:
  :mod:`~baselines.learners.sb3` PPO / SAC, :mod:`~baselines.learners.torchrl` MAPPO / IPPO,
  :mod:`~baselines.learners.rllib` PPO), and how to add one.
* What every learner shares, on no learner's library: :mod:`baselines.features` (the network
  input), :mod:`baselines.policy_config` (what a saved policy carries), :mod:`baselines.normalisation`,
  :mod:`baselines.shaping` (training-only reward shaping), :mod:`baselines.episodes` (flying a
  policy on seeded episodes and its metrics), :mod:`baselines.validation` (the learning curve and
  the best model), :mod:`baselines.rundir` (run directories), :mod:`baselines.options` and
  :mod:`baselines.residual` (options declared by learners), :mod:`baselines.policy`
  (:class:`~baselines.policy.BatchPolicy`, the ``act(observations)`` every baseline policy derives
  from its ``act_batch``), :mod:`baselines.devices`, :mod:`baselines.checks`.
* :mod:`baselines.evaluate` -- ``python -m baselines.evaluate``: policies side by side on fixed
  held-out seeds (table, plots, video), saved models loaded through the registry;
  :mod:`baselines.training` and :mod:`baselines.results` -- a run in its directory and its final
  evaluation.

``train.py`` at the repository root is the command line over the registry.
"""
