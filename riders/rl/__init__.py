"""Training machinery of the learned (PPO) rider.

Modules (only :mod:`~riders.rl.adapter`, :mod:`~riders.rl.export` and :mod:`~riders.rl.training`
need Stable-Baselines3 and torch, the ``[rl]`` extra; importing this package does not):

* :mod:`riders.rl.config` -- the training configuration (YAML keyed by env id) and its validation;
* :mod:`riders.rl.wrappers` -- batched training wrappers of the vector env: action scaling,
  neuromuscular lag, LQR-cost reward;
* :mod:`riders.rl.adapter` -- an SB3 ``VecEnv`` over the batched Gymnasium vector env;
* :mod:`riders.rl.export` -- an SB3 model and its ``VecNormalize`` statistics to a NumPy rider file;
* :mod:`riders.rl.training` -- the training run (run folder, callbacks, resume);
* :mod:`riders.rl.trust`, :mod:`riders.rl.tune`, :mod:`riders.rl.zoo` -- the trust boundary of run
  folders, the Optuna hyperparameter search, riders from rl-baselines3-zoo runs.

The held-out evaluation command is :mod:`riders.studies.heldout` (a layer above: this package
imports neither the studies nor the commands); the ride-time rider, its file and its constraints
are :mod:`riders.ppo`, which this package imports and which never imports it.

The neuromuscular lag that the learned riders may ride behind is :mod:`riders.neuromuscular`
(the one lag block of every rider).
"""
