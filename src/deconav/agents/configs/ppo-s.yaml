# PPO-S: eq. 10 plus the potential-based shaping of eq. 11-14 (sign slip fixed).
reward: default
credit_assignment: false
aux: false
