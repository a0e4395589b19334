"""Time jaxsel's compiled PPO the way every benchmark reports it: compile (with the first
chunk) apart, then a steady-state stretch of chunks."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp

from jaxsel import env as E
from jaxsel.agents.config import TrainConfig
from jaxsel.run.training import agent_sharding, compiled_train


def time_chunks(
    reward,
    config: TrainConfig,
    hps,
    seeds,
    chunks: int,
    devices: int = 1,
    init_mode: str = "bernoulli",
):
    """(compile + first chunk seconds, seconds for ``chunks`` further chunks) for the agents
    ``hps``/``seeds`` (leading agent axis) on the uncalibrated ``reward``; episodes start from
    Bernoulli(0.1) subsets or, with ``init_mode="empty"``, from the empty set."""
    env_params = E.EnvParams(
        reward=reward.params, init_p=0.1, init_mode=init_mode, max_steps=config.max_steps
    )
    sharding = agent_sharding(devices, len(seeds))
    init_v, chunk_v = compiled_train(config, sharding)
    keys = jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])
    t0 = time.perf_counter()
    rs = init_v(keys, hps, env_params)
    if sharding is not None:
        rs, hps = jax.device_put((rs, hps), sharding)
    rs, out = chunk_v(rs, hps, env_params)
    jax.block_until_ready(out)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(chunks):
        rs, out = chunk_v(rs, hps, env_params)
    jax.block_until_ready(out)
    return first, time.perf_counter() - t0
