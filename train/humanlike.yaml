# The human-like PPO rider (PPORider.pretrained("humanlike")): train/ppo.yaml's PPO with human
# constraints (riders.rl.constraints; docs/ppo.md, "Human constraints" and "The human-like rider"):
#   a gain-scheduled linear feedback (options.gain_schedule: the policy's mean is linear in what it
#   senses, each gain a quadratic in the speed, as the paper's speed-scheduled rider), the
#   neuromuscular lag G_nm, a 20 ms sensing + transport delay, what a person senses (no front
#   contact position), a 30 N m torque bound, and a small minimum torque-change cost. With the MLP
#   of train/ppo.yaml in place of the linear feedback its identified derivative gains were 1.6-2.9
#   times people's; with a 40 ms delay the speed-scheduled human fit itself falls at 2.2-6.1 m/s
#   (docs/ppo.md).
# The reward pays 10 per second of riding and weights the lateral cost 10: with train/ppo.yaml's 1
# and 5 a lagged, delayed rider that wobbles at 2.2 m/s costs more per second than it is paid, so
# going off the belt pays, and it never learned that speed (docs/ppo.md, "The human-like rider").
#   python train/ppo.py --config train/humanlike.yaml --out runs/humanlike
bikegym/Treadmill-v0:
  seed: 0
  total_timesteps: 4000000      # env steps, all sub-envs together (with 2 M seeds 1 and 2 had not learned 2.2 m/s)
  torch_threads: 1
  env:
    num_envs: 64                # batched sub-envs (TreadmillVectorEnv)
    dt: 0.02                    # control period [s]: 50 Hz, 4 physics steps of 5 ms
    speed: [1.8, 7.5]           # [m/s], drawn uniformly at each episode start (in the observation);
                                # from 1.8, below the slowest held-out 2.2 m/s, so that low speeds are drawn more
    duration: 60.0              # [s] per episode (3000 steps), as the held-out evaluation
    kwargs:                     # further TreadmillEnv arguments
      max_torque: 30.0          # [N m]: the torque bound (the identified riders peak at ~14 N m; 10 is too tight with the lag)
      alive_reward: 10.0        # weights of the env's named reward terms (bikegym.envs.rewards)
      heading_reward: 50.0
      lateral_reward: 10.0      # at most 10 per second on the belt: riding on always pays
      effort_reward: 0.5
  options:
    torque_scale: 30.0          # [N m] per unit policy action
    neuromuscular: true         # the command reaches the handlebar through G_nm
    observe_lag: true           # the policy also sees the lag state (an efference copy)
    wc: 13.634512116579701      # [rad/s], 2 pi 2.17 Hz
    zeta: 0.7071067811865475
    sensor_noise: 0.0           # observation noise std (one value or 8) [obs units]
    lqr_cost: null              # e.g. {schedule: true, keep_env_reward: true}: Table 4's cost at the episode's speed
    delay: 0.02                 # [s] sensing + transport delay (1 control period)
    observe_delay: true         # the policy also sees its pending command
    sensed: [phi, delta, phi_dot, delta_dot, psi, y_P, v]   # what a person senses (no y_Q)
    coarse: {}                  # e.g. {psi: 0.02, y_P: 0.05}: resolution [rad, m] of a coarse heading and position
    gain_schedule: 2            # the policy: linear in its inputs, gains quadratic in the speed (null: an MLP)
    torque_rate_cost: 0.25      # weight of the minimum torque-change cost: 0.25 (dT/dt / 30 N m/s)^2 per second
  normalize:
    obs: false                  # no running statistics: fixed physical scales below
    obs_scale: [0.1, 0.1, 0.5, 1.0, 0.1, 0.25, 0.25, 1.6]   # [rad, rad, rad/s, rad/s, rad, m, m, m/s]
    obs_offset: [0, 0, 0, 0, 0, 0, 0, 4.75]
    reward: true                # SB3 VecNormalize of the reward
    clip_obs: 10.0
    clip_reward: 10.0
  ppo:
    learning_rate: 1.0e-3       # (train/ppo.yaml: 3e-4) a linear policy from zero gains: larger steps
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
    net_arch: [64, 64]          # the value net's (the policy has no hidden layers: gain_schedule)
    activation: tanh
    log_std_init: -2.5          # (train/ppo.yaml: -1.5) exploration std 2.5 N m: a linear policy's noise is not squashed
    ortho_init: true
  eval:
    freq: 100000                # env steps between evaluations
    episodes: 10                # per speed, seeds 1000000 + i
    speeds: [2.2, 3.2, 4.3, 6.1, 7.3]
    duration: 60.0
    seed: 1000000
  checkpoint:
    freq: 250000
    keep: 3
