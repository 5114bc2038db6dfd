# Conventional DDPG: actor/critic, target networks with soft updates, Gaussian (or OU) noise.
name: ddpg
noise: gaussian
noise_std: 0.2
noise_std_final: 0.05
