# PPO-SC: PPO-S plus credit assignment (eq. 15-17, design section 3): the outcome reward is
# redistributed over N segments, a CACritic learns the new returns, AF = kappa AF_old + lambda AF_new.
reward: default
credit_assignment: true
ca_segments: 4
ca_kappa: 0.5
ca_lambda: 0.5
aux: false
