"""PNG plots of a training run: paper Figs 8 (reward, value loss), 9 (#features, Jaccard), 10
(correlation heatmap of the selected features). Written atomically."""

from __future__ import annotations

import warnings

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from jaxsel.io.atomic import atomic_path  # noqa: E402


def _save(fig, path):
    # A column name in a script the default font lacks (CJK, say) is drawn as boxes; the
    # plot is still right, so its per-glyph warnings are not the user's to read.
    with atomic_path(path, suffix=".png") as tmp, warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"Glyph \d+ .*missing from font")
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


MAX_COLUMNS_SHOWN = 40  # the features picture's columns: the chosen ones, then the best scored


def features(doc: dict, out_dir) -> str:
    """The run's answer as a picture, ``features.png``: every column (up to
    ``MAX_COLUMNS_SHOWN``: the chosen ones, then the best scored), its feature score, and how
    often the agents' final subsets held it (and the stability resamples, where run); the
    chosen columns in blue."""
    path = f"{out_dir}/features.png"
    _save(features_figure(doc), path)
    return path


def features_figure(doc: dict):
    """``features``' figure, unsaved."""
    names = list(doc["feature_names"])
    chosen = set(doc["selected"])
    raw = doc["feature_scores"]
    score = {n: (np.nan if raw.get(n) is None else float(raw[n])) for n in names}
    agents = [set(a["selected"]) for a in doc.get("agents", [])]
    held = {n: np.mean([n in a for a in agents]) if agents else np.nan for n in names}
    resampled = doc.get("stability", {}).get("frequency")

    def rank(n):
        return (n not in chosen, -np.nan_to_num(score[n], nan=-np.inf), n)

    shown = sorted(names, key=rank)[: max(MAX_COLUMNS_SHOWN, len(chosen))]
    x = np.arange(len(shown))
    colours = ["tab:blue" if n in chosen else "tab:gray" for n in shown]
    fig, ax = plt.subplots(2, 1, figsize=(max(6.0, 0.3 * len(shown) + 2), 5.6), sharex=True)
    ax[0].bar(x, [np.nan_to_num(score[n]) for n in shown], color=colours)
    ax[0].set(ylabel="feature score", title=_features_title(doc, len(shown), len(names)))
    width = 0.4 if resampled else 0.8
    ax[1].bar(x - (width / 2 if resampled else 0), [held[n] for n in shown], width,
              color=colours, label="agents' final subsets")  # fmt: skip
    if resampled:
        ax[1].bar(x + width / 2, [resampled.get(n, 0.0) for n in shown], width,
                  color=colours, alpha=0.45, hatch="//", label="stability resamples")  # fmt: skip
        ax[1].legend(fontsize=7, frameon=False)
    ax[1].set(ylabel="agents (resamples) holding it", ylim=(0, 1.05))
    ax[1].set_xticks(x, shown, rotation=90, fontsize=7)
    for label, name in zip(ax[1].get_xticklabels(), shown, strict=True):
        if name in chosen:
            label.set(color="tab:blue", fontweight="bold")
    return fig


def _features_title(doc: dict, shown: int, total: int) -> str:
    s = doc.get("summary", {})
    head = f"{len(doc['selected'])} of {total} columns chosen (blue)"
    if "test" in s:
        head += f": test {s['metric']} {s['test']:.3f}, all columns {s['test_all_columns']:.3f}"
    return head + (
        f"\nthe {shown} shown: the chosen, then the best scored" if shown < total else ""
    )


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


def front(points: list[dict], out_dir, selected_k: int | None = None) -> str:
    """The accuracy–size front of a run (``mask.json``'s ``front``): macro-F1 (R² for a
    regression target) against k on the reward's held-out rows (RF-verified) and on the test
    split; the selected point ringed."""
    k = np.array([p["k"] for p in points])
    head, metric = ("r2", "R²") if "r2" in points[0]["rf_test"] else ("f1", "macro-F1")
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for key, label, style in (
        ("rf_validation", "reward rows (RF-verified)", "o-"),
        ("rf_test", "test split", "s--"),
    ):
        ax.plot(k, [p[key][head] for p in points], style, label=label)
    if selected_k is not None:
        at = [p["rf_test"][head] for p in points if p["k"] == selected_k]
        if at:
            ax.plot([selected_k], at[:1], "o", ms=14, mfc="none", mec="black", label="selected")
    for p in points:
        lo, hi = min(p["count_penalty"]), max(p["count_penalty"])
        lams = f"λ = {lo:g}" if lo == hi else f"λ = {lo:g}–{hi:g}"
        ax.annotate(lams, (p["k"], p["rf_validation"][head]), fontsize=8,
                    textcoords="offset points", xytext=(4, 5))  # fmt: skip
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set(xlabel="features kept (k)", ylabel=metric, title="Accuracy–size front")
    ax.legend(fontsize=8)
    path = f"{out_dir}/front.png"
    _save(fig, path)
    return path


def size_curve(doc: dict, out_dir) -> str | None:
    """The size rule's curve (``mask.json``'s ``size_curve``): the searched and the fresh score
    against k, the fresh one's paired standard error to the best as a band, the best and the
    kept size marked; None where the run fixed its size (no curve)."""
    curve = doc.get("size_curve")
    if not curve:
        return None
    metric = "R²" if "r2" in doc["metrics"]["rf_test"] else "macro-F1"
    k = np.array([p["k"] for p in curve])
    fresh = np.array([p["fresh"] for p in curve])
    se = np.array([p["standard_error"] for p in curve])
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.plot(k, [p["searched"] for p in curve], "o--", color="0.55",
            label="searched judge (the verdicts the search climbed)")  # fmt: skip
    ax.plot(k, fresh, "o-", color="C0", label="fresh judge (verdicts no search step chose on)")
    ax.fill_between(k, fresh - se, fresh + se, color="C0", alpha=0.15, lw=0)
    for flag, marker, label in (("best", "*", "best"), ("chosen", "o", "kept")):
        at = [i for i, p in enumerate(curve) if p[flag]]
        if at:
            ax.plot(k[at], fresh[at], marker, ms=14, mfc="none", mec="black" if flag == "chosen"
                    else "C3", label=f"{label}: {int(k[at[0]])} columns")  # fmt: skip
    rule = doc["reward"].get("polish", {}).get("size_rule", {})
    title = "Size curve"
    if "max_loss" in rule:
        title += f" (kept: within min({rule['tolerance']:g} SE, {rule['max_loss']:g}) of the best)"
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set(xlabel="features kept (k)", ylabel=metric, title=title)
    ax.legend(fontsize=7)
    path = f"{out_dir}/size.png"
    _save(fig, path)
    return path


def stability(section: dict, selected, out_dir) -> str:
    """Each feature's selection frequency over the bootstrap resamples (``mask.json``'s
    ``stability``), most often first; the run's own selection in its own colour."""
    path = f"{out_dir}/stability.png"
    _save(stability_figure(section, selected), path)
    return path


def stability_figure(section: dict, selected):
    """``stability``'s figure, unsaved."""
    freq = section["frequency"]
    names = sorted(freq, key=lambda n: (-freq[n], n))
    chosen = set(selected)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.28 * len(names)), 3.8))
    colours = ["tab:blue" if n in chosen else "tab:gray" for n in names]
    ax.bar(range(len(names)), [freq[n] for n in names], color=colours)
    ax.set_xticks(range(len(names)), names, rotation=90, fontsize=7)
    # The run's features are named in blue too: a feature no resample picked has no bar.
    for label, name in zip(ax.get_xticklabels(), names, strict=True):
        if name in chosen:
            label.set(color="tab:blue", fontweight="bold")
    handles = [
        plt.Rectangle((0, 0), 1, 1, color=c)
        for c, shown in (("tab:blue", chosen), ("tab:gray", set(names) - chosen))
        if shown
    ]
    labels = [
        x
        for x, shown in (("the run's subset", chosen), ("other features", set(names) - chosen))
        if shown
    ]
    ax.legend(handles, labels, loc="upper right", fontsize=7, frameon=False)
    lo, hi = section["index_ci95"]
    ax.set(
        ylim=(0, 1.15),
        ylabel="selected in resamples",
        title=f"Stability over {section['resamples']} resamples\nNogueira index "
        f"{section['index']:.2f} (95% CI {lo:.2f}–{hi:.2f})",
    )
    return fig
