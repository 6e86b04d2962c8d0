# A longer phase 2 of the generalist, tried and not shipped (issue 23): phase 1's policy
# (generalist.yaml) trained 6 M more steps on site-busy floors with lookahead_scan at a quarter of
# the learning rate. It reached 98 % on site-static and 92 % on site-dynamic but lost env2-static
# (98 -> 65 %, timeouts): generalist-tune.yaml is the phase 2 shipped. docs/sites.md.
# deconav train site-busy --algo ppo-sca --config src/deconav/agents/configs/generalist-busy.yaml --seed 1
algo: ppo-sca
total_steps: 6000000
seed: 1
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
  goal_scale: 10.0              # one scale on every map (zero-shot on the paper's rooms)
  layout_episodes: 10
gamma: 0.995
lr: 0.000075
init_model: models/sites/generalist-phase1/model.pt
ent_coef: 0.003
reward_scale: 0.1
hidden_sizes: [128, 128]
credit_assignment: true
aux: true
eval_every: 500000
eval_episodes: 100
checkpoint_every: 200000
checkpoint_seconds: 600
sim_threads: 1
