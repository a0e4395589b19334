"""The learning agents: hand-written PPO and its typed configuration."""
