#!/usr/bin/env bash
set -euo pipefail
deconav train env1-static --algo ppo --steps 600000 --seed 0 --out benchmarks/results/reproduce-full/runs/env1-static/ppo-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ppo --steps 600000 --seed 1 --out benchmarks/results/reproduce-full/runs/env1-static/ppo-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ppo --steps 600000 --seed 2 --out benchmarks/results/reproduce-full/runs/env1-static/ppo-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ppo-s --steps 600000 --seed 0 --out benchmarks/results/reproduce-full/runs/env1-static/ppo-s-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ppo-s --steps 600000 --seed 1 --out benchmarks/results/reproduce-full/runs/env1-static/ppo-s-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ppo-s --steps 600000 --seed 2 --out benchmarks/results/reproduce-full/runs/env1-static/ppo-s-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ppo-sc --steps 600000 --seed 0 --out benchmarks/results/reproduce-full/runs/env1-static/ppo-sc-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ppo-sc --steps 600000 --seed 1 --out benchmarks/results/reproduce-full/runs/env1-static/ppo-sc-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ppo-sc --steps 600000 --seed 2 --out benchmarks/results/reproduce-full/runs/env1-static/ppo-sc-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ppo-sa --steps 600000 --seed 0 --out benchmarks/results/reproduce-full/runs/env1-static/ppo-sa-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ppo-sa --steps 600000 --seed 1 --out benchmarks/results/reproduce-full/runs/env1-static/ppo-sa-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ppo-sa --steps 600000 --seed 2 --out benchmarks/results/reproduce-full/runs/env1-static/ppo-sa-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ddpg --steps 300000 --seed 0 --out benchmarks/results/reproduce-full/runs/env1-static/ddpg-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ddpg --steps 300000 --seed 1 --out benchmarks/results/reproduce-full/runs/env1-static/ddpg-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-static --algo ddpg --steps 300000 --seed 2 --out benchmarks/results/reproduce-full/runs/env1-static/ddpg-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-dynamic --algo ppo --steps 1500000 --seed 0 --out benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-dynamic --algo ppo --steps 1500000 --seed 1 --out benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-dynamic --algo ppo --steps 1500000 --seed 2 --out benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-dynamic --algo ppo-s --steps 1500000 --seed 0 --out benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-s-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-dynamic --algo ppo-s --steps 1500000 --seed 1 --out benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-s-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-dynamic --algo ppo-s --steps 1500000 --seed 2 --out benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-s-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-dynamic --algo ppo-sc --steps 1500000 --seed 0 --out benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sc-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-dynamic --algo ppo-sc --steps 1500000 --seed 1 --out benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sc-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-dynamic --algo ppo-sc --steps 1500000 --seed 2 --out benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sc-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-dynamic --algo ppo-sa --steps 1500000 --seed 0 --out benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sa-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-dynamic --algo ppo-sa --steps 1500000 --seed 1 --out benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sa-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env1-dynamic --algo ppo-sa --steps 1500000 --seed 2 --out benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sa-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env2-static --algo ppo-s --steps 3000000 --seed 0 --out benchmarks/results/reproduce-full/runs/env2-static/ppo-s-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false --set path_hint=true --set anneal_lr=false --set ent_coef=0.003
deconav train env2-static --algo ppo-s --steps 3000000 --seed 1 --out benchmarks/results/reproduce-full/runs/env2-static/ppo-s-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false --set path_hint=true --set anneal_lr=false --set ent_coef=0.003
deconav train env2-static --algo ppo-s --steps 3000000 --seed 2 --out benchmarks/results/reproduce-full/runs/env2-static/ppo-s-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false --set path_hint=true --set anneal_lr=false --set ent_coef=0.003
deconav train env2-static --algo ppo-sca --steps 3000000 --seed 0 --out benchmarks/results/reproduce-full/runs/env2-static/ppo-sca-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false --set path_hint=true --set anneal_lr=false --set ent_coef=0.003
deconav train env2-static --algo ppo-sca --steps 3000000 --seed 1 --out benchmarks/results/reproduce-full/runs/env2-static/ppo-sca-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false --set path_hint=true --set anneal_lr=false --set ent_coef=0.003
deconav train env2-static --algo ppo-sca --steps 3000000 --seed 2 --out benchmarks/results/reproduce-full/runs/env2-static/ppo-sca-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false --set path_hint=true --set anneal_lr=false --set ent_coef=0.003
deconav train env2-static --algo ddpg --steps 300000 --seed 0 --out benchmarks/results/reproduce-full/runs/env2-static/ddpg-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env2-static --algo ddpg --steps 300000 --seed 1 --out benchmarks/results/reproduce-full/runs/env2-static/ddpg-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env2-static --algo ddpg --steps 300000 --seed 2 --out benchmarks/results/reproduce-full/runs/env2-static/ddpg-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false
deconav train env2-dynamic --algo ppo-sa --steps 3000000 --seed 0 --out benchmarks/results/reproduce-full/runs/env2-dynamic/ppo-sa-s0 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false --set path_hint=true --set anneal_lr=false --set ent_coef=0.003
deconav train env2-dynamic --algo ppo-sa --steps 3000000 --seed 1 --out benchmarks/results/reproduce-full/runs/env2-dynamic/ppo-sa-s1 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false --set path_hint=true --set anneal_lr=false --set ent_coef=0.003
deconav train env2-dynamic --algo ppo-sa --steps 3000000 --seed 2 --out benchmarks/results/reproduce-full/runs/env2-dynamic/ppo-sa-s2 --quiet --set eval_every=100000 --set eval_episodes=100 --set tensorboard=false --set path_hint=true --set anneal_lr=false --set ent_coef=0.003
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ppo-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ppo-s0-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ppo-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ppo-s1-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ppo-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ppo-s2-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ppo-s-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ppo-s-s0-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ppo-s-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ppo-s-s1-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ppo-s-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ppo-s-s2-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ppo-sc-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ppo-sc-s0-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ppo-sc-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ppo-sc-s1-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ppo-sc-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ppo-sc-s2-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ppo-sa-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ppo-sa-s0-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ppo-sa-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ppo-sa-s1-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ppo-sa-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ppo-sa-s2-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ddpg-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ddpg-s0-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ddpg-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ddpg-s1-1000.json
deconav eval env1-static benchmarks/results/reproduce-full/runs/env1-static/ddpg-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/ddpg-s2-1000.json
deconav eval env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/ppo-s0-1000.json
deconav eval env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/ppo-s1-1000.json
deconav eval env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/ppo-s2-1000.json
deconav eval env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-s-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/ppo-s-s0-1000.json
deconav eval env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-s-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/ppo-s-s1-1000.json
deconav eval env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-s-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/ppo-s-s2-1000.json
deconav eval env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sc-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/ppo-sc-s0-1000.json
deconav eval env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sc-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/ppo-sc-s1-1000.json
deconav eval env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sc-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/ppo-sc-s2-1000.json
deconav eval env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sa-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/ppo-sa-s0-1000.json
deconav eval env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sa-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/ppo-sa-s1-1000.json
deconav eval env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sa-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/ppo-sa-s2-1000.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-s-s0 --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ppo-s-s0-50.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-s-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ppo-s-s0-1000.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-s-s1 --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ppo-s-s1-50.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-s-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ppo-s-s1-1000.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-s-s2 --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ppo-s-s2-50.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-s-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ppo-s-s2-1000.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-sca-s0 --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ppo-sca-s0-50.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-sca-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ppo-sca-s0-1000.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-sca-s1 --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ppo-sca-s1-50.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-sca-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ppo-sca-s1-1000.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-sca-s2 --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ppo-sca-s2-50.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-sca-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ppo-sca-s2-1000.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ddpg-s0 --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ddpg-s0-50.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ddpg-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ddpg-s0-1000.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ddpg-s1 --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ddpg-s1-50.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ddpg-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ddpg-s1-1000.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ddpg-s2 --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ddpg-s2-50.json
deconav eval env2-static benchmarks/results/reproduce-full/runs/env2-static/ddpg-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/ddpg-s2-1000.json
deconav eval env2-dynamic benchmarks/results/reproduce-full/runs/env2-dynamic/ppo-sa-s0 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-dynamic/ppo-sa-s0-1000.json
deconav eval env2-dynamic benchmarks/results/reproduce-full/runs/env2-dynamic/ppo-sa-s1 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-dynamic/ppo-sa-s1-1000.json
deconav eval env2-dynamic benchmarks/results/reproduce-full/runs/env2-dynamic/ppo-sa-s2 --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-dynamic/ppo-sa-s2-1000.json
deconav eval env1-static astar --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/astar-1000.json
deconav eval env1-static rrt-connect --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/rrt-connect-1000.json
deconav eval env1-static rrt-star --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/rrt-star-1000.json
deconav eval env1-static rrt --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-static/rrt-1000.json
deconav eval env2-static astar --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/astar-50.json
deconav eval env2-static astar --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/astar-1000.json
deconav eval env2-static rrt-connect --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/rrt-connect-50.json
deconav eval env2-static rrt-connect --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/rrt-connect-1000.json
deconav eval env2-static rrt-star --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/rrt-star-50.json
deconav eval env2-static rrt-star --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/rrt-star-1000.json
deconav eval env2-static rrt --episodes 50 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/rrt-50.json
deconav eval env2-static rrt --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-static/rrt-1000.json
deconav eval env1-dynamic astar --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/astar-1000.json
deconav eval env1-dynamic astar-replan --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/astar-replan-1000.json
deconav eval env2-dynamic astar --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-dynamic/astar-1000.json
deconav eval env2-dynamic astar-replan --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-dynamic/astar-replan-1000.json
deconav eval env1-dynamic /work/main/models/env1-dynamic/ppo-sca-lookahead --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env1-dynamic/shipped-ppo-sca-lookahead-1000.json
deconav eval env2-dynamic /work/main/models/env2-dynamic/ppo-sca-lookahead --episodes 1000 --seed 0 --json > benchmarks/results/reproduce-full/evals/env2-dynamic/shipped-ppo-sca-lookahead-1000.json
deconav render env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-s-s0 --seed 1 --out benchmarks/results/reproduce-full/pictures/env2-static-ppo-s.png
deconav render env2-static benchmarks/results/reproduce-full/runs/env2-static/ppo-sca-s0 --seed 1 --out benchmarks/results/reproduce-full/pictures/env2-static-ppo-sca.png
deconav render env2-static benchmarks/results/reproduce-full/runs/env2-static/ddpg-s0 --seed 1 --out benchmarks/results/reproduce-full/pictures/env2-static-ddpg.png
deconav render env2-static astar --seed 1 --out benchmarks/results/reproduce-full/pictures/env2-static-astar.png
deconav render env2-static rrt-connect --seed 1 --out benchmarks/results/reproduce-full/pictures/env2-static-rrt-connect.png
deconav render env2-static rrt-star --seed 1 --out benchmarks/results/reproduce-full/pictures/env2-static-rrt-star.png
deconav render env2-static rrt --seed 1 --out benchmarks/results/reproduce-full/pictures/env2-static-rrt.png
deconav render env1-dynamic benchmarks/results/reproduce-full/runs/env1-dynamic/ppo-sa-s0 --seed 1 --out benchmarks/results/reproduce-full/pictures/env1-dynamic-ppo-sa.png
deconav render env1-dynamic astar-replan --seed 1 --out benchmarks/results/reproduce-full/pictures/env1-dynamic-astar-replan.png
