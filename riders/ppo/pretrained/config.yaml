bikegym/Treadmill-v0:
  env_id: bikegym/Treadmill-v0
  seed: 0
  total_timesteps: 2000000
  torch_threads: 1
  env:
    num_envs: 64
    dt: 0.02
    speed:
    - 2.0
    - 7.5
    duration: 60.0
    kwargs:
      effort_reward: 0.5
      heading_reward: 50.0
      lateral_reward: 5.0
      max_torque: 10.0
  options:
    torque_scale: 10.0
    neuromuscular: false
    wc: 13.634512116579701
    zeta: 0.7071067811865475
    sensor_noise: 0.0
    lqr_cost: null
  normalize:
    obs: false
    obs_scale:
    - 0.1
    - 0.1
    - 0.5
    - 1.0
    - 0.1
    - 0.25
    - 0.25
    - 1.6
    obs_offset:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 4.75
    reward: true
    clip_obs: 10.0
    clip_reward: 10.0
    epsilon: 1.0e-08
  ppo:
    learning_rate: 0.0003
    lr_schedule: linear
    n_steps: 64
    batch_size: 1024
    n_epochs: 10
    gamma: 0.995
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    target_kl: null
    net_arch:
    - 64
    - 64
    activation: tanh
    log_std_init: -1.5
    ortho_init: true
  eval:
    freq: 100000
    episodes: 10
    speeds:
    - 2.2
    - 3.2
    - 4.3
    - 6.1
    - 7.3
    duration: 60.0
    seed: 1000000
  checkpoint:
    freq: 250000
    keep: 3
