# The generalist (issue 23): one policy for construction floors it has never seen, trained on a
# stream of generated site-dynamic floors. Why each choice: docs/sites.md, "The generalist".
algo: ppo-sca
total_steps: 8000000
seed: 0
num_envs: 32
reward_options:
  collision_penalty: -60.0
  progress_metric: geodesic     # shaping on the true map: no local minima behind walls or stacks
  geodesic_resolution: 0.1
env:
  beams: 72
  path_hint: true               # on the known plan: through doors, not round the clutter
  obstacle_tracks: 3
  action_lookahead: 20          # 4 s, on the known plan and the tracked movers
  lookahead_switch: true
  lookahead_turnback: true
  lookahead_reflect: true
  goal_scale: 10.0              # one scale on every map (zero-shot on the paper's rooms)
  layout_episodes: 10
gamma: 0.995
ent_coef: 0.003
reward_scale: 0.1
hidden_sizes: [128, 128]
credit_assignment: true
aux: true
eval_every: 500000
eval_episodes: 200
checkpoint_every: 200000
checkpoint_seconds: 600
sim_threads: 1
