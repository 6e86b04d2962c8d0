# site-static plus people and things that move: 1-3 workers walking between work spots and
# pausing there, up to one cart, and up to two pieces of material dropped mid-episode.
name: site-dynamic
description: site-static with workers, a cart and material dropped mid-episode
extends: site-static
crowd:
  workers: [1, 3]
  worker_speed: [0.1, 0.3]
  pause: [2.0, 10.0]
  carts: [0, 1]
  drops: [0, 2]
  drop_appear: [20, 300]
