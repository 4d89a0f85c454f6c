# PPO on TerrainRL/RoverGrid-v0, in the style of RL Baselines3 Zoo (hyperparams/ppo.yml).
# `terrain-rl train --config experiments/configs/ppo_rovergrid.yaml --out runs/ppo_rovergrid`
TerrainRL/RoverGrid-v0:
  n_envs: 32
  n_timesteps: !!float 1.5e6
  policy: MultiInputPolicy
  vec_env: native            # the batched numpy env behind an SB3 VecEnv adapter; or subproc
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), features_extractor_kwargs=dict(features_dim=128))"
  env_kwargs:
    action_type: arcs
    sensing: lidar
  n_steps: 128
  batch_size: 1024
  n_epochs: 4
  learning_rate: !!float 5e-4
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
