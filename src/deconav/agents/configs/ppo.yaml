# PPO: the paper's baseline, base reward of eq. 10 only (+60 goal, -30 collision, -0.15 per step).
# Fig. 8a: the paper reports it learns to stay in place.
reward: base
credit_assignment: false
aux: false
