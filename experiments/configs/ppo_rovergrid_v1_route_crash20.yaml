# The route-guided v1 config (ppo_rovergrid_v1_route.yaml) with twice its crash penalty (20 against 10): a
# measured variant, not pursued: seed 0 at 400,000 steps scored 83 / 4 / 13 held out (success / crash / timeout,
# %) against the shipped config's 93 / 6 / 1 at the same length (design notes, "Twice the crash penalty").
# `python experiments/train_seeds.py --config experiments/configs/ppo_rovergrid_v1_route_crash20.yaml --seeds 0 1 2 --timesteps 400000 --run trainrun_crash20`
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
    crash_penalty: 20.0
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
