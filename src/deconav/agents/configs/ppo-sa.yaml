# PPO-SA: PPO-S plus the auxiliary reward-distribution model (eq. 18-19, design section 4):
# heads on the actor's hidden layer predict each action's reward mean and variance.
reward: default
credit_assignment: false
aux: true
aux_coef: 0.1
aux_to_policy: true
