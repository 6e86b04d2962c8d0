# PPO-SCA: PPO-S with both credit assignment and the auxiliary model (the paper never names it).
reward: default
credit_assignment: true
ca_segments: 4
ca_kappa: 0.5
ca_lambda: 0.5
aux: true
aux_coef: 0.1
aux_to_policy: true
