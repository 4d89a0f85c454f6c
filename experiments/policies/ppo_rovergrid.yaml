# PPO on TerrainRL/RoverGrid-v0, in the style of RL Baselines3 Zoo (hyperparams/ppo.yml).
# `terrain-rl train --config experiments/configs/ppo_rovergrid.yaml --out runs/ppo_rovergrid`
# Second iteration (the README's numbers): the scanner also covers the ground just ahead of the bumper (tilts
# down to −60°, 36 lines), stops every 1.5 m, and the learning rate decays linearly (Zoo `lin_`). The first
# iteration (default scan plan −40° … −5°, stops every 2 m, constant 5e-4) reached 75 % on the held-out set.
TerrainRL/RoverGrid-v0:
  n_envs: 32
  n_timesteps: !!float 1.5e6
  policy: MultiInputPolicy
  vec_env: native
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), features_extractor_kwargs=dict(features_dim=128))"
  env_kwargs:
    action_type: arcs
    sensing: lidar
    scan_distance: 1.5
    scan_plan: {lines: 36, tilt_start_deg: -60.0, tilt_end_deg: -5.0, fov_deg: 100.0, resolution_deg: 1.0}
  n_steps: 128
  batch_size: 1024
  n_epochs: 4
  learning_rate: lin_5e-4
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  eval_freq: 50000
  eval_episodes: 50
  eval_envs: 10
  checkpoint_freq: 100000
  torch_threads: 1
  seed: 0
