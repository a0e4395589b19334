"""A run's answer in plain words: the columns chosen, the score to trust (the held-out test
split's, beside all columns'), the search's own estimate named as optimistic, and the warnings
a user must see (a subset below all columns beyond noise, nothing beating chance).

``summary_of`` gives these facts as ``mask.json``'s ``summary`` (``PPOSelector.summary_``);
``summary_lines`` words them for the terminal.
"""

from __future__ import annotations

import math

from jaxsel.errors import listed

ROWS = {
    "oob": "out-of-bag on every judge row",
    "kfold": "out-of-fold by blocks on every judge row",
    "holdout": "on the reward's held-out rows",
}


def summary_of(doc: dict) -> dict:
    """The facts of the summary from a mask document."""
    m = doc["metrics"]
    regression = "r2" in m["rf_test"]
    head = "r2" if regression else "f1"
    test, test_all = m["rf_test"][head], m["rf_test_all_features"][head]
    n_test = int(doc["dataset"].get("n_test", 0))
    se = _standard_error(test, test_all, n_test, regression)
    size = doc["reward"].get("polish", {}).get("size_rule") or {}
    out = {
        "selected": list(doc["selected"]),
        "n_features": len(doc["feature_names"]),
        "metric": "R²" if regression else "macro-F1",
        "test": test,
        "test_all_columns": test_all,
        "test_rows": n_test,
        "test_standard_error": se,
        "below_all_columns": bool(se is not None and test_all - test > 2 * se),
        "search_estimate": m["rf_validation"][head],
        "search_estimate_all_columns": m.get("rf_validation_all_features", {}).get(head),
        "search_rows": ROWS.get(doc["reward"].get("verdict"), ROWS["holdout"]),
        "beats_chance": size.get("beats_chance"),
    }
    if "best_size" in size and "max_loss" in size:
        out["size"] = {
            "best_k": size["best_size"],
            "best_fresh": size["best_fresh"],
            "chosen_k": size["chosen_size"],
            "chosen_fresh": size["chosen_fresh"],
            "slack": size["slack"],
            "max_loss": size["max_loss"],
            "tolerance": size["tolerance"],
        }
    if "front" in doc:
        own = doc.get("config", {}).get("reward", {}).get("count_penalty")
        out["front"] = [
            {
                "k": p["k"],
                "test": p["rf_test"][head],
                "selected": p["selected"],
                "count_penalty": list(p.get("count_penalty", [])),
                "chosen": p["selected"] == doc["selected"],
            }
            for p in doc["front"]
        ]
        verify_top = doc.get("config", {}).get("selection", {}).get("verify_top")
        out["front_choice"] = {
            "count_penalty": own,
            "penalties": sum(len(p["count_penalty"]) for p in out["front"]),
            # a grid's agents each have at most 2 candidates verified (``search.select``)
            "verified_per_agent": None if verify_top is None else min(int(verify_top), 2),
            "verify_top": verify_top,
        }
    return out


def _standard_error(a: float, b: float, n: int, regression: bool) -> float | None:
    """The binomial standard error of the difference of two classification scores on the same
    ``n`` rows, taken as independent (None for R², whose error the document does not carry,
    or no rows); rows in blocks err together, so it is a floor, not the whole noise."""
    if regression or n < 1 or not (0 <= a <= 1 and 0 <= b <= 1):
        return None
    return math.sqrt((a * (1 - a) + b * (1 - b)) / n)


def summary_lines(s: dict) -> list[str]:
    """The summary in plain words, for the end of a command's output."""
    metric, k, d = s["metric"], len(s["selected"]), s["n_features"]
    rows = f" on {s['test_rows']:,} test rows the selection never saw" if s["test_rows"] else ""
    lines = [
        f"selected {k} of {d} columns: {listed(s['selected'], 12)}",
        f"score to trust: test {metric} {s['test']:.3f}{rows} "
        f"(all {d} columns: {s['test_all_columns']:.3f})",
    ]
    if s["below_all_columns"]:
        lines.append(
            f"warning: the selected columns score {s['test_all_columns'] - s['test']:.3f} below "
            f"all columns on the test split, more than twice the difference's standard error "
            f"({s['test_standard_error']:.3f}); keep more columns (--max-loss 0 keeps the best "
            "size of the curve, --k N sets the size)"
        )
    if s["beats_chance"] is False:
        lines.append(
            "no column beats chance: no subset tried predicted better than the majority by "
            "more than the best of as many random subsets would; kept the single best column"
        )
    size = s.get("size")
    if size and s["beats_chance"] is not False:
        line = (
            f"size: best at {size['best_k']} columns ({size['best_fresh']:.3f} on fresh "
            f"verdicts); chose {size['chosen_k']} ({size['chosen_fresh']:.3f})"
        )
        if size["chosen_k"] != size["best_k"]:
            cap = size["slack"] >= size["max_loss"] - 1e-12
            line += (
                f", within max_loss {size['max_loss']:g}"
                if cap
                else f", within {size['tolerance']:g} standard error ({size['slack']:.3f})"
            )
            line += " (--max-loss 0 keeps the best size)"
        lines.append(line)
    estimate = f"the search's own estimate: {metric} {s['search_estimate']:.3f}"
    if s["search_estimate_all_columns"] is not None:
        estimate += f" (all columns {s['search_estimate_all_columns']:.3f})"
    lines.append(f"{estimate}, {s['search_rows']}: optimistic, the search chose on those rows")
    if "front" in s:
        lines.append(f"front (k, test {metric}, columns; * the selected point):")
        lines += [
            f"{'*' if p.get('chosen') else ' '} {p['k']:>3}  {p['test']:.3f}  "
            f"{listed(p['selected'])}"
            for p in s["front"]
        ]
        choice = s.get("front_choice") or {}
        if choice.get("count_penalty") is not None:
            lines.append(
                f"the selected point is the one at the reward's own count penalty "
                f"({choice['count_penalty']:g}, one of {choice['penalties']} penalties); its agent "
                "trained beside the others, sharing the judge's calibrations"
                + _verified_words(choice)
                + ", so it can differ from a run of that penalty alone"
            )
    return lines


def _verified_words(choice: dict) -> str:
    """How many candidates the judge verified per agent of the front's grid and how many it
    verifies for a lone agent (``verify_top``), where the document records it."""
    per, top = choice.get("verified_per_agent"), choice.get("verify_top")
    if per is None:
        return ""
    one = "candidate" if per == 1 else "candidates"
    return f", and the judge verified {per} {one} per agent ({top} for a lone one)"
