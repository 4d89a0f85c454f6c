# PPO on TerrainRL/RoverGrid-v1 with the route hint (guidance: route; 8–20 m missions on 32 m lunar and field terrains, scan-on-demand), in the
# style of RL Baselines3 Zoo. The v0 config's network and PPO settings; the 32 rovers step over 2 worker
# processes (env_workers), so the LIDAR stops run on both cores.
# `python experiments/train_seeds.py --config experiments/configs/ppo_rovergrid_v1_route.yaml --seeds 0 1 2 --timesteps 600000`
TerrainRL/RoverGrid-v1:
  n_envs: 32
  env_workers: 2
  n_timesteps: !!float 1.5e6
  policy: MultiInputPolicy
  vec_env: native
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), features_extractor_kwargs=dict(features_dim=128))"
  env_kwargs:
    action_type: arcs
    sensing: lidar
    guidance: route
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
