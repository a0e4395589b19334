"""Figs 4, 5, 8, 9, 10: the learning-rate × clip-range grid and the training dynamics.

One compiled program trains the 3 × 3 grid lr ∈ {1e-4, 1e-3, 1e-2} × clip ∈ {0.2, 0.3, 0.4}
(seed 0) on the robot data. Writes per-setting curves of episode return and value loss
(``lr_sweep.png`` at clip 0.2, ``clip_sweep.png`` at lr 1e-3), the base agent's (lr 1e-3,
clip 0.2) reward / value loss and subset size / Jaccard of consecutive final subsets
(``dynamics_reward_value_loss.png``, ``dynamics_features_jaccard.png``; one point per PPO
update, each the mean over the episodes that ended in it), the correlation heatmaps of its
best subset at four stages (``dynamics_heatmaps.png``) and a table (``training_dynamics.md``).

    python experiments/training_dynamics.py [--quick] [--combo 1+2+3+5]
"""

from __future__ import annotations

import argparse
import io
import json
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common as C  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxsel import plots  # noqa: E402
from jaxsel.agents.config import Hyperparams  # noqa: E402
from jaxsel.io.atomic import atomic_path, write_text  # noqa: E402
from jaxsel.reward import RewardWeights  # noqa: E402
from jaxsel.run import RunSpec, train_run  # noqa: E402

LRS = (1e-4, 1e-3, 1e-2)
CLIPS = (0.2, 0.3, 0.4)
KEYS = ("episodes", "episode_return", "value_loss", "n_features", "jaccard")


def _save(fig, path):
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


def _sweep_plot(curves, agents, label_of, title, path):
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    for a in agents:
        c = curves[a]
        ep = np.cumsum(np.nan_to_num(c["episodes"]))
        ax[0].plot(ep, c["episode_return"], label=label_of(a))
        ax[1].plot(ep, c["value_loss"], label=label_of(a))
    ax[0].set(xlabel="episodes", ylabel="mean episode return", title=f"{title}: episode reward")
    ax[1].set(xlabel="episodes", ylabel="value loss", yscale="log", title=f"{title}: value loss")
    ax[0].legend(fontsize=8)
    _save(fig, path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    C.add_mode_arguments(ap)
    C.add_combo_argument(ap)
    args = ap.parse_args(argv)
    mode, results = C.mode_from_args(args)
    combo = C.combo_from_args(args, mode)
    ds = C.dataset(combo)
    spec = RunSpec(
        config=mode.train_config(checkpoint_every=0),
        base=Hyperparams(),
        grid={"lr": list(LRS), "clip_eps": list(CLIPS)},
        seeds=[0],
        weights=RewardWeights.default(),
        reward_config=mode.reward_config,
        selection=mode.selection,
    )
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        doc = train_run(ds, spec, out=run_dir, progress=False)
        lines = [json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines()]
        shutil.copy(run_dir / "metrics.jsonl", results / "training_dynamics_metrics.jsonl")
    settings = [(lr, clip) for lr in LRS for clip in CLIPS]  # expand_grid's agent order
    n_agents = len(settings)
    curves = [
        {
            k: np.array([v for ln in lines for v in ln["updates_per_agent"][k][a]], dtype=float)
            for k in KEYS
        }
        for a in range(n_agents)
    ]
    base = settings.index((1e-3, 0.2))
    _sweep_plot(
        curves,
        [settings.index((lr, 0.2)) for lr in LRS],
        lambda a: f"lr {settings[a][0]:g}",
        "clip 0.2",
        results / "lr_sweep.png",
    )
    _sweep_plot(
        curves,
        [settings.index((1e-3, c)) for c in CLIPS],
        lambda a: f"clip {settings[a][1]:g}",
        "lr 1e-3",
        results / "clip_sweep.png",
    )
    per_update = [
        {
            k: (None if not np.isfinite(curves[base][k][u]) else float(curves[base][k][u]))
            for k in KEYS
        }
        for u in range(len(curves[base]["episodes"]))
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for path in plots.training_curves(per_update, tmp):
            shutil.copy(path, results / f"dynamics_{Path(path).name}")
    stages = sorted({max(0, round(f * len(lines)) - 1) for f in (0.25, 0.5, 0.75, 1.0)})
    fig, axes = plt.subplots(1, len(stages), figsize=(5 * len(stages), 4.6))
    train = ds.train()
    for ax, s in zip(np.atleast_1d(axes), stages, strict=True):
        idx = lines[s]["best_subset_per_agent"][base]
        names = [ds.feature_names[i] for i in idx]
        corr = np.corrcoef(train.X[:, idx], rowvar=False) if len(idx) >= 2 else np.ones((1, 1))
        ax.imshow(np.nan_to_num(np.atleast_2d(corr)), vmin=-1, vmax=1, cmap="coolwarm")
        ax.set_xticks(range(len(names)), names, rotation=70, ha="right", fontsize=6)
        ax.set_yticks(range(len(names)), names, fontsize=6)
        ax.set_title(f"update {lines[s]['update']} ({len(names)} features)", fontsize=9)
    fig.suptitle("Correlation of the best subset so far (lr 1e-3, clip 0.2)")
    _save(fig, results / "dynamics_heatmaps.png")
    out = io.StringIO()
    out.write(C.header() + "\n\n")
    out.write(
        f"3 × 3 grid, seed 0, {combo} kg, {mode.ppo_steps} env steps per agent, one program "
        f"({doc['provenance']['wall_clock_s']:.1f} s wall-clock with selection). Return: mean "
        "episode return over the first and the last 10 % of updates; subset and RF reward: "
        "each agent's RF-verified pick.\n\n"
    )
    out.write(
        "| lr | clip | return (first 10 %) | return (last 10 %) | final #features | "
        "final Jaccard | RF-verified reward | RF macro-F1 (val) |\n"
    )
    out.write("|---|---|---|---|---|---|---|---|\n")
    for a, (lr, clip) in enumerate(settings):
        c = curves[a]
        tenth = max(1, len(c["episode_return"]) // 10)
        agent = doc["agents"][a]
        out.write(
            f"| {lr:g} | {clip:g} | {np.nanmean(c['episode_return'][:tenth]):.4f} | "
            f"{np.nanmean(c['episode_return'][-tenth:]):.4f} | "
            f"{np.nanmean(c['n_features'][-tenth:]):.2f} | {np.nanmean(c['jaccard'][-tenth:]):.3f} | "
            f"{agent['rf_reward']:.4f} | {agent['rf_f1']:.4f} |\n"
        )
    write_text(results / "training_dynamics.md", out.getvalue())
    print(out.getvalue())
    print(f"wrote {results / 'training_dynamics.md'} and the figures")


if __name__ == "__main__":
    main()
