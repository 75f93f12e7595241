# The human-like PPO rider (PPORider.pretrained("humanlike")): train/ppo.yaml's PPO with human
# constraints (riders.ppo.constraints; docs/ppo.md, "Human constraints" and "The human-like rider"):
#   a gain-scheduled linear feedback (options.gain_schedule: the policy's mean is linear in what it
#   senses, each gain a quadratic in the speed, as the paper's speed-scheduled rider) behind the
#   neuromuscular lag G_nm, with no efference copy for the policy (options.policy_copy: false: only
#   the value net reads the lag state) and no delay beyond G_nm (the paper's G_nm stands for the
#   person's sensing and transport delay; with 20 ms more the human fit itself falls at 3.2 m/s).
#   It senses roll angle and rate, steer rate, heading, rear lateral position and speed, not the steer
#   angle (people's identified controllers have no steer-angle gain) nor y_Q, its steer rate with
#   0.1 rad/s of noise in training; a 30 N m torque bound and a small minimum torque-change cost.
# The reward pays 10 per second of riding and keeps the heading cost, but has no lateral-position
# cost: staying on the 1 m belt is the only reason to steer back to its centre, so the rider's
# lateral-position loop can stay slow (a fast one is identified as a steer-angle gain, docs/ppo.md,
# "Why these constraints"). An entropy bonus (ppo.ent_coef 0.005) keeps the copy-free linear policy
# exploring: without it its exploration std collapsed and it did not balance in 2 M steps.
# Seed 0 passes the paper's per-speed gain test at 9 of the 15 Table 3 speeds; seeds 1-3 at 0, 6 and 5
# (each rides 100 % of the held-out episodes; docs/ppo.md, "Seeds").
#   python train/ppo.py --config train/humanlike.yaml --out runs/humanlike
bikegym/Treadmill-v0:
  seed: 0
  total_timesteps: 4000000      # env steps, all sub-envs together (its periodic evaluation: 98-100 % from 3.5 M steps)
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
      lateral_reward: 0.0       # no lateral-position cost, only the belt edge (seed 0: a y_P loop of 2.7-3.0 s at 2.2-4.3 m/s; with 10, 1.7-2.3 s)
      effort_reward: 0.5
  options:
    torque_scale: 30.0          # [N m] per unit policy action
    neuromuscular: true         # the command reaches the handlebar through G_nm
    observe_lag: true           # the lag state is observed ...
    policy_copy: false          # ... by the value net only: the policy's weights on it are held at 0
    wc: 13.634512116579701      # [rad/s], 2 pi 2.17 Hz
    zeta: 0.7071067811865475
    sensor_noise: [0, 0, 0, 0.1, 0, 0, 0, 0]   # observation noise std per OBS_NAMES [obs units]: 0.1 rad/s on the steer rate (training only)
    lqr_cost: null              # e.g. {schedule: true, keep_env_reward: true}: Table 4's cost at the episode's speed
    delay: 0.0                  # [s] sensing + transport delay beyond G_nm
    observe_delay: true         # (with a delay: the policy also sees its pending commands)
    sensed: [phi, phi_dot, delta_dot, psi, y_P, v]   # no steer angle delta, no front contact y_Q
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
    ent_coef: 0.005             # (train/ppo.yaml: 0) an entropy bonus: the copy-free linear policy keeps exploring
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
