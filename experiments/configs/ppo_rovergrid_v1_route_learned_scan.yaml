# The route-guided v1 config (ppo_rovergrid_v1_route.yaml) with the LIDAR stops an action of the policy
# (scan_policy: learned; action 9 stands still for a step and scans) instead of the on-demand rule: the issue's
# optional learned "stop and scan", measured on one seed at the length of the other one-seed variants and not
# pursued: held out 70 / 8 / 22 (success / crash / timeout, %) against the on-demand seed's 93 / 6 / 1 (design notes,
# "A learned stop and scan").
# `terrain-rl train --config experiments/configs/ppo_rovergrid_v1_route_learned_scan.yaml --timesteps 400000 --out trainrun_learned_scan/seed_0 --no-progress`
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
    scan_policy: learned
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
