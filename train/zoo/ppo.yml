# rl-baselines3-zoo hyperparameters of the learned rider (the settings of train/ppo.yaml, zoo format):
#   OMP_NUM_THREADS=1 python -m rl_zoo3.train --algo ppo --env bikegym/Treadmill-v0 --gym-packages bikegym \
#       -conf train/zoo/ppo.yml --num-threads 1
# (one BLAS and one torch thread: a multi-threaded OpenBLAS makes the env's resets ~20x slower on a small CPU)
# Plain YAML: nothing here is eval'd by zoo (policy_kwargs and normalize are mappings, not strings).
# The rider of a zoo run: python -m riders.cli.export_zoo export logs/ppo/bikegym-Treadmill-v0_1 (docs/ppo.md).
bikegym/Treadmill-v0:
  n_envs: 64                       # zoo's DummyVecEnv of 64 single TreadmillEnv
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  env_kwargs:
    dt: 0.02                       # control period [s]: 50 Hz, 4 physics steps of 5 ms
    speed: [2.0, 7.5]              # [m/s], uniform at each episode start (in the observation)
    max_episode_steps: 3000        # 60 s at dt = 0.02 s (the registration's 12000 is 60 s at 5 ms)
    max_torque: 10.0               # [N m], the env's action bound
    heading_reward: 50.0           # weights of the env's named reward terms (bikegym.envs.rewards)
    lateral_reward: 5.0
    effort_reward: 0.5
  env_wrapper:
    # fixed physical observation scales, (obs - offset) / scale [rad, rad, rad/s, rad/s, rad, m, m, m/s]
    - riders.rl.wrappers.FixedObsNormalizationEnv:
        offset: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.75]
        scale: [0.1, 0.1, 0.5, 1.0, 0.1, 0.25, 0.25, 1.6]
    # policy actions in [-1, 1], times 10 N m
    - riders.rl.wrappers.ScaledActionEnv:
        torque_scale: 10.0
  normalize: {norm_obs: false, norm_reward: true}   # SB3 VecNormalize of the reward only (gamma: below)
  learning_rate: lin_3e-4          # linear decay to 0
  n_steps: 64                      # 64 envs x 64 = 4096 steps per update
  batch_size: 1024
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}   # tanh MLPs (SB3's default activation)
    log_std_init: -1.5
    ortho_init: true
