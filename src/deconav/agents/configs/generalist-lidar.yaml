# The generalist, phase 3, shipped as models/sites/generalist (issue 23): phase 2's policy
# (generalist-tune.yaml, models/sites/generalist-phase2; it was models/sites/generalist when
# this phase ran) learns 2 M more steps on site-dynamic with the movers from the lidar tracker
# on the floor's known plan (obstacle_source: tracker) instead of their true states: what a
# robot sees. Why: docs/sites.md.
# deconav train site-dynamic --algo ppo-sca --config src/deconav/agents/configs/generalist-lidar.yaml --seed 4
algo: ppo-sca
total_steps: 2000000
seed: 4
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
  lookahead_scan: true          # the clutter the plan lacks, as the lidar sees it
  obstacle_source: tracker      # the movers from the lidar alone, on the known plan
  goal_scale: 10.0              # one scale on every map (zero-shot on the paper's rooms)
  layout_episodes: 10
gamma: 0.995
lr: 0.0001
init_model: models/sites/generalist-phase2/model.pt
ent_coef: 0.003
reward_scale: 0.1
hidden_sizes: [128, 128]
credit_assignment: true
aux: true
eval_every: 0
eval_episodes: 100
checkpoint_every: 200000
checkpoint_seconds: 600
sim_threads: 1
