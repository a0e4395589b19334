"""``train_run``: a run from the top. The spec is resolved against the data (``inputs``),
the reward and agents built and trained in chunks with calibration between (``training``),
the subset selected (``selection``), measured on the test split (``search.heldout``) and
documented (``document``); ``mask.json``, the plots and the metrics go to the output folder
(``io.run_folder``). ``resume`` continues from the newest good checkpoint and ends with the
same mask as an uninterrupted run."""

from __future__ import annotations

import contextvars
import threading
import time
import warnings
from concurrent.futures import Future
from pathlib import Path

import numpy as np

from jaxsel import caches, compile_cache, distributed
from jaxsel.errors import JaxselError
from jaxsel.io.checkpoint import Checkpoints
from jaxsel.io.export import named_metrics, save_mask, widen_document
from jaxsel.io.run_folder import open_out
from jaxsel.progress import stage
from jaxsel.reward import fresh_judge
from jaxsel.run import training
from jaxsel.run.document import run_document
from jaxsel.run.inputs import resolve
from jaxsel.run.selection import select_stage
from jaxsel.run.spec import RunSpec
from jaxsel.run.stability import stability_section
from jaxsel.run.summary import summary_of
from jaxsel.search.heldout import front_points, names_of, test_metrics


def train_run(
    dataset,
    spec: RunSpec,
    out: Path | None = None,
    resume: bool = False,
    progress: int = 2,
    cache_dir=caches.DEFAULT,
) -> dict | None:
    """Train, select, export. Returns the mask document (also written to ``out``); None on
    every process of a multi-process run but process 0. ``progress``: 0 silent, 1 each stage's
    line, 2 the bars too. ``cache_dir``: where compiled programs and verdicts are kept
    (``caches.using``: the user's cache folder, None for none, or a folder). The warning
    filters are the caller's again on return."""
    with caches.using(cache_dir), warnings.catch_warnings():
        # Forests fitted on two threads at once (the test-split baseline beside the judge)
        # make scikit-learn's config hand-off to joblib race and warn once per tree, hundreds
        # of lines of a harmless warning (scikit-learn issue #32631); the forests are fine.
        warnings.filterwarnings(
            "ignore",
            message=r"`sklearn\.utils\.parallel\.delayed` should be used",
            category=UserWarning,
        )
        return _train_run(dataset, spec, out, resume, progress)


def _train_run(dataset, spec, out, resume, progress) -> dict | None:
    t_start = time.perf_counter()
    compile_cache.enable()
    inputs = resolve(dataset, spec)  # every refusal before anything is written
    spec, dataset = inputs.spec, inputs.dataset
    if spec.selection.stability and distributed.multi_process():
        raise JaxselError(
            "stability resamples run in one process: leave stability out", "stability"
        )
    fingerprint = inputs.whole.fingerprint()
    identity = spec.identity(fingerprint)
    if out is not None:
        run_doc = {"identity": identity, "config": spec.resolved(), "dataset": fingerprint}
        resume = open_out(out, identity, run_doc, resume)
    primary = distributed.is_primary()
    progress = int(progress) if primary else 0
    with stage("fitting the reward and compiling the agents' start", progress):
        run = training.build(inputs)
    config = spec.config
    ckpt = (
        Checkpoints(out / "checkpoints", config.keep_checkpoints)
        if out is not None and config.checkpoint_every
        else None
    )
    if resume:
        training.resume(run, ckpt, identity, out)
    rc = spec.reward_config
    # The all-features test baseline depends on the data alone: fit it on a spare thread, one
    # core, while the training loop (mostly on the other) compiles and runs.
    everything = np.ones(dataset.n_features, bool)
    test_all_job = (
        _in_background(test_metrics, dataset, everything, rc, n_jobs=1) if primary else None
    )
    training.train(run, out, ckpt, identity, progress)
    if ckpt is not None:
        ckpt.close()
    sel = select_stage(run, progress)
    judge_all = run.reward.rf_metrics(everything[None])[0]
    run.reward.judge.save_store()
    fresh_judge.save_store(run.reward)
    distributed.check_same(sel.mask, "the selected subset")
    rf_seconds = distributed.each_process(run.reward.judge.seconds)
    if not primary:  # the files and the test split's metrics are process 0's
        distributed.finish()
        return None
    measured = (test_all_job, judge_all, rf_seconds)
    doc = _documented(run, sel, out, progress, measured, (identity, fingerprint), t_start)
    distributed.finish()
    return doc


def _documented(run, sel, out, progress, measured, ident, t_start) -> dict:
    """The selection measured on the test split, its plots and stability, its document
    (written to ``out``); ``measured``: the all-features test job, the judge's all-features
    metrics and each process's judge seconds; ``ident``: the run's (identity, fingerprint)."""
    test_all_job, judge_all, rf_seconds = measured
    identity, fingerprint = ident
    inputs, spec = run.inputs, run.spec
    dataset, rc = inputs.dataset, spec.reward_config
    test_job = _in_background(test_metrics, dataset, sel.mask, rc)
    front = front_points(sel.front, dataset, rc) if sel.front else None
    if out is not None:
        from jaxsel import plots  # matplotlib: only where there is a folder to draw into

        diagnostics = out / "diagnostics"  # the RL run's own curves, for those who tune it
        diagnostics.mkdir(exist_ok=True)
        plots.training_curves(run.curves, diagnostics)
        X = dataset.train().X[:, sel.mask]
        plots.correlation_heatmap(X, names_of(dataset, sel.mask), diagnostics)
        if front:
            plots.front(front, out, selected_k=int(sel.mask.sum()))
    task = dataset.task
    metrics = {
        "rf_test": test_job.result(),
        "rf_test_all_features": test_all_job.result(),
        "rf_validation": named_metrics(sel.rf["metrics"], task),
        "rf_validation_all_features": named_metrics(judge_all, task),
        "proxy_validation": named_metrics(sel.proxy["metrics"], task),
    }
    stable = stability_section(inputs.whole, spec, progress) if spec.selection.stability else None
    wall_s = time.perf_counter() - t_start
    doc = run_document(
        run, sel, metrics, identity, wall_s,
        fingerprint=fingerprint, front=front, stability=stable, rf_seconds=rf_seconds,
    )  # fmt: skip
    doc = widen_document(doc, inputs.whole.feature_names, inputs.dropped)
    doc["summary"] = summary_of(doc)
    if out is not None:
        from jaxsel import plots

        plots.features(doc, out)
        plots.size_curve(doc, out)
        if stable:
            plots.stability(stable, doc["selected"], out)
        save_mask(out / "mask.json", doc)
    return doc


def _in_background(fn, *args, **kwargs) -> Future:
    """``fn(*args, **kwargs)`` on a daemon thread; ``.result()`` waits for it and re-raises.
    For RF fits, whose tree building releases the GIL. A daemon, not a ThreadPoolExecutor's
    worker, so that a run that fails elsewhere exits at once instead of waiting for the fit."""
    job = Future()
    context = contextvars.copy_context()  # the run's cache folders (``caches.using``)

    def work():
        try:
            job.set_result(context.run(fn, *args, **kwargs))
        except BaseException as e:  # handed to whoever waits on the result
            job.set_exception(e)

    threading.Thread(target=work, daemon=True).start()
    return job
