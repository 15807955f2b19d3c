"""Run a study on Dask: a local cluster by default, or an existing one (``scheduler=ADDRESS``).

``run_study(study, out)``: the variants not yet in ``out`` (found by their keys, see ``study``) are cut into
batches (one Dask task each, so the per-task overhead is spread over several variants), each batch's rows are
written as one part file when it comes back (``results``), ``results.csv`` is rewritten every few seconds and at
the end, a text progress bar goes to stderr, and the report is written at the end. Each worker process loads the
robot once (``evaluate``'s per-process cache; ``load`` compiles into the per-user cache, so a cluster compiles
at most once per machine) and keeps the last plans. An interrupted study (Ctrl-C, a killed process, a lost
cluster) resumes where it stopped when run again with the same ``out``: finished variants are not redone. A
variant that fails is a row (``status`` fail or error), and a task that kills its worker at every try (Dask's
``KilledWorker``) is recorded as an error for its variants: neither stops the study. A task that fails in any
other way (the variants' own exceptions are rows already, so this is the cluster: a worker that cannot import
armgen, a lost scheduler) stops the study with that error, recording nothing for its variants.

Local clusters: ``workers`` processes of one thread each (the loop and the planner are single-threaded C and
numpy; Dask's nanny sets OMP/MKL/OpenBLAS to one thread in each).
"""

from __future__ import annotations

import logging
import math
import os
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

from . import results
from .evaluate import evaluate_batch
from .study import Study, Variant
from .study import load as load_study

__all__ = ["DEFAULT_WORKERS", "ClusterError", "StudyRun", "batches", "default_out", "run_study"]

DEFAULT_WORKERS = min(os.cpu_count() or 1, 2) if os.cpu_count() else 1
MAX_BATCH = 16  # variants per task at most: a lost task loses at most this many (~10-20 s of work)
TASKS_PER_WORKER = 4  # at least this many tasks per worker when there are enough variants (load balance)
FLUSH_S = 5.0  # results.csv is rewritten at most this often while parts arrive
# Dask starts its workers with MALLOC_TRIM_THRESHOLD_=65536, so that glibc hands freed memory back at once. Set at
# all, it also stops glibc's dynamic mmap threshold: every array of a variant (a 22 s run at 5 kHz: 100 k rows)
# is a fresh mmap whose pages fault in one by one, 3 million faults and +100 % time per variant on this VM
# (bench/README.md). The local workers run with glibc's defaults, as a plain process does; a remote cluster's
# workers are the user's to start (the README gives the Dask config file that does the same).
LOCAL_WORKER_CONFIG = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


class ClusterError(RuntimeError):
    """The study cannot run on Dask: no Dask installed, or a task failed as a whole (not one variant's error)."""


@dataclass
class StudyRun:
    """What ``run_study`` did.

    Attributes:
        study, out: the study and its results folder.
        rows: every finished row of this study, in variant order (earlier runs' included).
        resumed: rows that were finished before this run; ``evaluated``: rows evaluated now.
        wall_s: wall time of this run [s] (cluster start and report included); ``start_s``: starting (or
            connecting to) the cluster [s]; ``compute_s``: from the first task submitted to the last row
            written [s] (each worker's first task loads the robot).
        workers: worker processes (threads) used; ``scheduler``: its address.
        interrupted: the run stopped before every variant was done (``limit``, Ctrl-C).
        files: the files written.
    """

    study: Study
    out: Path
    rows: list[dict[str, Any]]
    resumed: int = 0
    evaluated: int = 0
    wall_s: float = 0.0
    start_s: float = 0.0
    compute_s: float = 0.0
    workers: int = 0
    scheduler: str = ""
    interrupted: bool = False
    files: list[Path] = field(default_factory=list)

    def counts(self) -> dict[str, int]:
        """Rows per status (pass, fail, error)."""
        out = {"pass": 0, "fail": 0, "error": 0}
        for row in self.rows:
            out[str(row.get("status"))] = out.get(str(row.get("status")), 0) + 1
        return out


def default_out(study: Study) -> Path:
    """``out/sweep/<study name>``."""
    return Path("out") / "sweep" / study.name


def batches(variants: list[Variant], workers: int, size: int | None = None) -> list[list[Variant]]:
    """Consecutive batches: ``size`` each, or by default enough for ``TASKS_PER_WORKER`` tasks per worker, at
    most ``MAX_BATCH`` variants per task."""
    if size is None:
        size = max(1, min(MAX_BATCH, math.ceil(len(variants) / (TASKS_PER_WORKER * max(1, workers)))))
    return [variants[i:i + size] for i in range(0, len(variants), size)]


class _Bar:
    """``[#####.....] 40/100 variants (38 pass, 2 fail, 0 error), 1.9/s, ETA 31 s`` on stderr."""

    def __init__(self, total: int, done: int, stream: TextIO | None, width: int = 30) -> None:
        self.total, self.done, self.stream, self.width = total, done, stream, width
        self.start = time.perf_counter()
        self.first = done
        self.counts = {"pass": 0, "fail": 0, "error": 0}
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self.last = -math.inf

    def update(self, rows: list[dict[str, Any]], force: bool = False) -> None:
        self.done += len(rows)
        for row in rows:
            self.counts[str(row.get("status"))] = self.counts.get(str(row.get("status")), 0) + 1
        if self.stream is None:
            return
        now = time.perf_counter()
        if not (force or self.tty or now - self.last >= 10.0 or self.done >= self.total):
            return  # a log file gets a line every 10 s, not one per batch
        self.last = now
        fraction = self.done / max(1, self.total)
        filled = int(self.width * fraction)
        rate = (self.done - self.first) / max(now - self.start, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        eta_text = f"ETA {eta:.0f} s" if math.isfinite(eta) else "ETA ?"
        counts = ", ".join(f"{v} {k}" for k, v in self.counts.items())
        line = (f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} variants ({counts} this "
                f"run), {rate:.2f}/s, {eta_text}")
        end = "" if self.tty and self.done < self.total else "\n"
        self.stream.write(("\r" if self.tty else "") + line + end)
        self.stream.flush()

    def close(self) -> None:
        if self.stream is not None and self.tty and self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()


def run_study(study: Study | str | Path, out: str | Path | None = None, *, scheduler: str | None = None,
              workers: int | None = None, batch_size: int | None = None, limit: int | None = None,
              progress: TextIO | None = sys.stderr, report: bool = True, plots: bool = True) -> StudyRun:
    """Run every variant of ``study`` not yet finished in ``out``; returns a ``StudyRun``.

    Args:
        study: a ``Study`` or a study file.
        out: the results folder (default ``out/sweep/<name>``); a folder of an earlier run of the same study
            resumes it.
        scheduler: the address of a running Dask scheduler (``tcp://host:8786``); None: a local cluster of
            ``workers`` processes, started and stopped here.
        workers: local worker processes (default ``DEFAULT_WORKERS``: the cores, at most 2).
        batch_size: variants per task (default: see ``batches``).
        limit: evaluate at most this many variants in this run (the rest stay to do).
        progress: where the progress bar goes (None: nowhere).
        report, plots: write the summary (and its plots) at the end.
    """
    started = time.perf_counter()
    if not isinstance(study, Study):
        study = load_study(study)
    out = Path(out) if out is not None else default_out(study)
    out.mkdir(parents=True, exist_ok=True)
    results.remove_unfinished(out)
    results.write_json(out / "study.json", study.to_dict())
    variants = study.variants()
    index = {v.key: v.index for v in variants}
    done = {}
    for row in results.read_parts(out):
        if row.get("key") in index:  # a row of this study (rows of an earlier version of it stay in parts/)
            row["variant"] = index[row["key"]]  # the key is the variant; its place is this study's
            done[row["key"]] = row
    todo = [v for v in variants if v.key not in done]
    if limit is not None:
        todo = todo[:max(0, limit)]
    axes = [a.name for a in study.axes]
    run = StudyRun(study=study, out=out, rows=results.merge(done.values()), resumed=len(done))
    bar = _Bar(len(variants), len(done), progress)
    if progress is not None:
        progress.write(f"armgen sweep: {study.name}: {len(variants)} variants, {len(done)} finished before, "
                       f"{len(todo)} to run now -> {out}/\n")
        progress.flush()
    if todo:
        try:
            _run_on_dask(study, todo, out, axes, run, bar, scheduler, workers, batch_size, progress)
        except KeyboardInterrupt:
            run.interrupted = True
            if progress is not None:
                progress.write("\narmgen sweep: interrupted; finished variants are kept: run again to resume\n")
        finally:
            bar.close()
            run.rows = results.merge(run.rows)  # it starts as the rows done before
            results.write_csv(out / "results.csv", run.rows, axes)
    else:
        results.write_csv(out / "results.csv", run.rows, axes)
    run.evaluated = len(run.rows) - run.resumed
    run.interrupted = run.interrupted or len(run.rows) < len(variants)
    run.files.append(out / "results.csv")
    if report:
        from .report import write_report  # matplotlib only here

        run.files += write_report(study, run.rows, out, plots=plots, run=run)
    run.wall_s = time.perf_counter() - started
    return run


def _run_on_dask(study: Study, todo: list[Variant], out: Path, axes: list[str], run: StudyRun, bar: _Bar,
                 scheduler: str | None, workers: int | None, batch_size: int | None,
                 progress: TextIO | None) -> None:
    try:
        import dask
        from distributed import Client, LocalCluster, as_completed
        from distributed.scheduler import KilledWorker
    except ImportError as exc:  # a base install
        raise ClusterError(f"armgen sweep runs on Dask: pip install 'armgen[sweep]' (dask, distributed); "
                           f"{exc}") from exc
    cluster = None
    started = time.perf_counter()
    if scheduler is None:
        n = workers or DEFAULT_WORKERS
        with dask.config.set(LOCAL_WORKER_CONFIG):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                                   silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        client = Client(scheduler, timeout="30s")
    try:
        run.scheduler = client.scheduler.address
        run.workers = max(1, sum(client.nthreads().values()))
        if progress is not None:
            where = f"a local cluster of {run.workers}" if cluster is not None else \
                f"{run.scheduler} ({run.workers} worker threads)"
            progress.write(f"armgen sweep: running on {where}\n")
            progress.flush()
        # One copy of the study per worker, not one per task (its variant list stays here).
        run.start_s = time.perf_counter() - started
        submitted = time.perf_counter()
        shipped = client.scatter(replace(study, _variants=[]), broadcast=True)
        groups = batches(todo, run.workers, batch_size)
        futures = {client.submit(evaluate_batch, shipped, group, pure=False): group for group in groups}
        last_flush = time.perf_counter()
        try:
            for future in as_completed(futures):
                group = futures.pop(future)
                if future.status == "error":
                    exc = future.exception()
                    if not isinstance(exc, KilledWorker):
                        # evaluate_batch turns every variant's own exception into its row: a task that fails
                        # as a whole is the cluster's problem (a worker without armgen, a lost scheduler).
                        # Nothing is recorded for its variants: they run when the study resumes.
                        raise ClusterError(f"armgen sweep: a task of {len(group)} variant(s) failed on the cluster "
                                           f"({type(exc).__name__}: {exc}); nothing recorded for them (do the "
                                           f"workers import armgen and see the robot?)") from exc
                    rows = [_task_error(v, exc) for v in group]  # the variant killed its worker at every try
                else:
                    rows = future.result()
                results.write_csv(results.part_path(out, rows), rows, axes)
                run.rows.extend(rows)
                bar.update(rows)
                if time.perf_counter() - last_flush >= FLUSH_S:
                    results.write_csv(out / "results.csv", results.merge(run.rows), axes)
                    last_flush = time.perf_counter()
        finally:
            run.compute_s = time.perf_counter() - submitted
            client.cancel(list(futures))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _task_error(variant: Variant, exc: BaseException | None) -> dict[str, Any]:
    """The row of a variant whose task failed as a whole (e.g. it killed its worker process each try)."""
    text = f"{type(exc).__name__}: {exc}" if exc is not None else "the task failed"
    return {"variant": variant.index, "key": variant.key, **variant.values, "status": "error",
            "reason": f"task failed: {text}", "error": text}
