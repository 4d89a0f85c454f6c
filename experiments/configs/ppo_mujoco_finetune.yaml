# Fine-tuning the shipped grid-trained policy (experiments/policies/ppo_rovergrid.npz) in the MuJoCo rover:
# `terrain-rl train --config experiments/configs/ppo_mujoco_finetune.yaml --init-weights experiments/policies/ppo_rovergrid.npz --out runs/ppo_mujoco_finetune`
# The env and the network are the grid policy's (experiments/configs/ppo_rovergrid.yaml), acting every 0.5 s as on
# the grid (dt: each command held for five 10 Hz control ticks); one process per env (the MuJoCo rover has no batched
# env), a tenth of the grid run's learning rate, decaying, so the grid policy is adjusted to the physics rather than
# relearnt, and a validation every 8,000 steps to keep the best. About 11 minutes on 2 cores.
TerrainRL/RoverMujoco-v0:
  n_envs: 8
  n_timesteps: !!float 4e4
  policy: MultiInputPolicy
  vec_env: subproc
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), features_extractor_kwargs=dict(features_dim=128))"
  env_kwargs:
    action_type: arcs
    dt: 0.5
    sensing: lidar
    scan_distance: 1.5
    scan_plan: {lines: 36, tilt_start_deg: -60.0, tilt_end_deg: -5.0, fov_deg: 100.0, resolution_deg: 1.0}
  n_steps: 128
  batch_size: 256
  n_epochs: 4
  learning_rate: lin_5e-5
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.005
  vf_coef: 0.5
  max_grad_norm: 0.5
  eval_freq: 8000
  eval_episodes: 30
  eval_envs: 6
  checkpoint_freq: 60000
  torch_threads: 1
  seed: 0
