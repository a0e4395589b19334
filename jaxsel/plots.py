"""PNG plots of a training run: paper Figs 8 (reward, value loss), 9 (#features, Jaccard), 10
(correlation heatmap of the selected features). Written atomically."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxsel.io.atomic import atomic_path  # noqa: E402


def _save(fig, path):
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


def training_curves(updates: list[dict], out_dir) -> list[str]:
    """``updates``: one dict per PPO update (agent-mean): episodes, episode_return, value_loss,
    n_features, jaccard. x-axis: cumulative finished episodes."""
    if not updates:
        return []
    ep = np.cumsum([u["episodes"] for u in updates])
    col = {k: np.array([u[k] for u in updates], dtype=float) for k in updates[0]}
    written = []
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].plot(ep, col["episode_return"])
    ax[0].set(xlabel="episodes", ylabel="mean episode return", title="Episode reward")
    ax[1].plot(ep, col["value_loss"], color="tab:red")
    ax[1].set(xlabel="episodes", ylabel="value loss", title="Value loss", yscale="log")
    path = f"{out_dir}/reward_value_loss.png"
    _save(fig, path)
    written.append(path)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].plot(ep, col["n_features"], color="tab:green")
    ax[0].set(xlabel="episodes", ylabel="#features in final subsets", title="Subset size")
    ax[1].plot(ep, col["jaccard"], color="tab:purple")
    ax[1].set(
        xlabel="episodes", ylabel="Jaccard", ylim=(0, 1.02), title="Consecutive final subsets"
    )
    path = f"{out_dir}/features_jaccard.png"
    _save(fig, path)
    written.append(path)
    return written


def correlation_heatmap(X, names, out_dir) -> str:
    names = list(names)
    fig, ax = plt.subplots(figsize=(1.2 + 0.45 * len(names), 1 + 0.4 * len(names)))
    if len(names) >= 2:
        corr = np.corrcoef(np.asarray(X, dtype=np.float64), rowvar=False)
    else:
        corr = np.ones((len(names), len(names)))
    im = ax.imshow(np.nan_to_num(corr), vmin=-1, vmax=1, cmap="coolwarm")
    ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(len(names)), names, fontsize=8)
    for i in range(len(names)):
        for j in range(len(names)):
            ax.text(j, i, f"{corr[i, j]:.2f}", ha="center", va="center", fontsize=7)
    fig.colorbar(im, ax=ax, shrink=0.8)
    ax.set_title("Correlation of the selected features (train rows)")
    path = f"{out_dir}/selected_correlation.png"
    _save(fig, path)
    return path
