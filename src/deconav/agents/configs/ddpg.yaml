# DDPG (Stable-Baselines3) on the continuous action space: the off-policy baseline of the paper.
# The same task as PPO-S (shaped reward of eq. 14, rewards x 0.1, 128-128 hidden layers);
# learner settings as rl-baselines3-zoo's DDPG. See docs/training.md, "DDPG baseline".
algo: ddpg
reward: default
reward_scale: 0.1
num_envs: 16
learning_rate: 1.0e-3
buffer_size: 1000000
learning_starts: 10000
batch_size: 256
tau: 0.005
gamma: 0.99
train_freq: 1
gradient_steps: 4        # per vector step of 16 envs: 0.25 updates per transition
action_noise: normal
noise_sigma: 0.15
hidden_sizes: [128, 128]
activation: relu
