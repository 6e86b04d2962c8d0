# site-dynamic on a busier day: up to 4 workers and 2 carts on a floor (a crowd the size of the
# paper's env2-dynamic on floors from 4 m a side up): training floors with dense crowds
# (agents/configs/generalist-busy.yaml, a phase 2 of the generalist tried on it: docs/sites.md).
name: site-busy
description: site-static with 1-4 workers, up to 2 carts and material dropped mid-episode
extends: site-static
crowd:
  workers: [1, 4]
  worker_speed: [0.1, 0.3]
  pause: [2.0, 10.0]
  carts: [0, 2]
  drops: [0, 2]
  drop_appear: [20, 300]
