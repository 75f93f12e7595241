# Optuna search space of train/tune.py for train/ppo.yaml, keyed by env id like the config.
# Each entry: a dotted key of the config -> a distribution:
#   {type: float, low: L, high: H[, log: true | step: S]}, {type: int, low: L, high: H[, log | step]},
#   {type: categorical, choices: [A, B, ...]} (any YAML values, lists included)
# Every key must be in the config (an env argument not in env.kwargs: add it with -s env.kwargs.NAME=VALUE).
bikegym/Treadmill-v0:
  ppo.learning_rate: {type: float, low: 1.0e-4, high: 1.0e-3, log: true}
  ppo.gamma: {type: float, low: 0.98, high: 0.999}
  ppo.gae_lambda: {type: float, low: 0.9, high: 0.99}
  ppo.n_epochs: {type: int, low: 4, high: 20}
  ppo.clip_range: {type: categorical, choices: [0.1, 0.2, 0.3]}
  ppo.log_std_init: {type: float, low: -2.5, high: -0.5}
  ppo.net_arch: {type: categorical, choices: [[64, 64], [128, 128], [256, 256]]}
  env.kwargs.heading_reward: {type: float, low: 5.0, high: 100.0, log: true}
  env.kwargs.lateral_reward: {type: float, low: 0.5, high: 20.0, log: true}
