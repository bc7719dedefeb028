"""The campaign engine: plan the runs, skip the stored ones, execute the rest, store each one
as it finishes, then judge the criteria and write the report.  Besides its runs 0 … n−1 a
campaign runs its nominal run (index −1: the target without the varied values), the
reference of relative criteria and of the report.

The engine never cares where a run executes (:mod:`.executors`) or how (:mod:`.worker`'s
back-ends).  Interrupting it (Ctrl-C, a killed process) loses at most the runs in flight;
starting it again with the same campaign and folder runs only what is missing.  A run lost by
the executor (a killed worker) is given to the executor again, up to ``max_lost`` times.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from .. import interrupts
from ..progress import bar
from .executors import DaskPool, LocalPool, make_executor
from .lock import FolderLock
from .sampling import NOMINAL
from .sampling import plan as make_plan
from .spec import CampaignSpec
from .store import Store

MAX_LOST = 3


class Progress:
    """The campaign's bar (tqdm, on a terminal only): runs stored of the total, how many are
    not ok, the rate and the time left."""

    def __init__(self, label: str, total: int, stored: int, stream: TextIO | None) -> None:
        self.bad = 0
        self._bar = bar(total, label, unit="run", quiet=stream is None, initial=stored)
        self._bar.set_postfix_str("0 not ok")

    def update(self, status: str | None = None, force: bool = False) -> None:
        if status is not None:
            self.bad += status != "ok"
            self._bar.set_postfix_str(f"{self.bad} not ok", refresh=False)
            self._bar.update(1)
        elif force:
            self._bar.refresh()

    def close(self) -> None:
        self._bar.close()


@dataclass
class CampaignOutcome:
    folder: Path
    total: int
    counts: dict[str, int]
    ran: int
    elapsed_s: float
    interrupted: bool = False
    criteria: list[dict[str, Any]] = field(default_factory=list)
    passed: bool | None = None
    report: Path | None = None
    executor: str = ""


@functools.cache
def code_digest() -> str:
    """Hash of the softfmu code that runs, computes metrics and builds FMUs (every .py and
    .c file of the package)."""
    h = hashlib.sha256()
    pkg = Path(__file__).resolve().parent.parent
    for f in sorted(p for ext in ("*.py", "*.c") for p in pkg.rglob(ext) if "__pycache__" not in p.parts):
        h.update(str(f.relative_to(pkg)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _check_code(store: Store, folder: Path, backend: str, n_stored: int) -> None:
    """Warn when the runs still to do would run on other code than the stored ones (the
    fingerprint covers the definition and the data, not softfmu itself)."""
    old, new = store.meta("code"), code_digest()
    if old is not None and old != new and n_stored:
        keep = " (the fmu back-end keeps the FMUs it started with)" if backend in ("fmu", "native") else ""
        print(
            f"warning: {folder}: its {n_stored} stored runs were made by other softfmu code "
            f"({old}, this is {new}); the remaining runs use this code{keep}. "
            "Use --restart to start over.",
            file=sys.stderr,
            flush=True,
        )
    store.set_meta("code", new)


def run_campaign(
    spec: CampaignSpec,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: TextIO | None = sys.stderr,
    retry_failed: bool = False,
    restart: bool = False,
    report: bool = True,
    executor: LocalPool | DaskPool | None = None,
) -> CampaignOutcome:
    """Run every missing run of ``spec`` into the folder ``out``; see the module docstring.

    The folder is locked for the whole call (:class:`.lock.FolderLock`: a second process is
    refused); stored series are verified first and damaged or missing ones run again."""
    with FolderLock(out):
        return _run_campaign(
            spec, Path(out), workers, scheduler, progress, retry_failed, restart, report, executor
        )


def _run_campaign(
    spec: CampaignSpec,
    folder: Path,
    workers: int | None,
    scheduler: str | None,
    progress: TextIO | None,
    retry_failed: bool,
    restart: bool,
    report: bool,
    executor: LocalPool | DaskPool | None,
) -> CampaignOutcome:
    t_start = time.perf_counter()
    plan = make_plan(spec)
    with Store(folder, fresh=restart) as store:
        store.bind(spec.fingerprint(), spec.definition(), force=restart)
        for msg in store.verify():
            print(f"softfmu campaign: {folder}: {msg}", file=sys.stderr, flush=True)
        if retry_failed:
            store.forget(("error", "crashed"))
        stored = store.done()
        todo = deque(i for i in range(NOMINAL, spec.n_runs) if i not in stored)
        for i in (NOMINAL, 0):
            plan.task(i)  # a definition error shows now, not with a pool running
        if todo:
            _check_code(store, folder, spec.target.backend, len(stored))
        system = plan.prepare(folder) if todo else None
        prog = Progress(spec.name, spec.n_runs + 1, spec.n_runs + 1 - len(todo), progress)
        ran = 0
        interrupted = False
        ex = None
        if todo:
            ex = executor or make_executor(workers, scheduler)
        inflight: dict[Any, int] = {}
        stack = contextlib.ExitStack()
        lost = dict.fromkeys(todo, 0)
        crashed = dict.fromkeys(todo, 0)
        try:
            if ex is not None:
                window = 2 * ex.slots
                prog.update(force=True)
                # Ctrl-C / SIGTERM are acted on here, between two results (a signal raised
                # at any bytecode can land in a finalizer, where Python ignores it)
                stack.enter_context(interrupts.deferred())
                while todo or inflight:
                    if interrupts.pending:
                        raise KeyboardInterrupt
                    while todo and len(inflight) < window:
                        i = todo.popleft()
                        task = plan.task(i)
                        task["system"] = system
                        inflight[ex.submit(task)] = i
                    for fut in ex.wait(list(inflight), timeout=1.0):
                        i = inflight.pop(fut)
                        try:
                            res = fut.result()
                        except ex.lost_errors as exc:
                            ex.lost(fut)
                            lost[i] += 1
                            if lost[i] <= MAX_LOST:
                                todo.appendleft(i)
                                continue
                            res = {
                                "index": i,
                                "status": "crashed",
                                "params": plan.values(i),
                                "message": f"lost {lost[i]} times by the executor: "
                                f"{type(exc).__name__}: {exc}",
                                "metrics": None,
                                "timings": {},
                            }
                        except Exception as exc:  # the executor delivered an error instead of a result
                            res = {
                                "index": i,
                                "status": "error",
                                "params": plan.values(i),
                                "message": f"{type(exc).__name__}: {exc}",
                                "metrics": None,
                                "timings": {},
                            }
                        if res["status"] == "interrupted":  # stopped by a signal: not a result
                            res = {**res, "status": "crashed", "message": "interrupted: " + res["message"]}
                        if res["status"] == "crashed" and crashed[i] < spec.target.retries:
                            crashed[i] += 1
                            todo.appendleft(i)
                            continue
                        store.put(res, attempts=1 + crashed[i] + lost[i])
                        ran += 1
                        prog.update(res["status"])
                    prog.update()
        except KeyboardInterrupt:
            interrupted = True
            if ex is not None:
                ex.cancel(list(inflight))
        except BaseException:
            interrupted = True  # stop the workers at once, then let the error through
            raise
        finally:
            stack.close()  # the signal handlers as they were
            prog.close()
            if ex is not None and executor is None:
                ex.close(abort=interrupted)
        counts: dict[str, int] = {}
        for i, status in store.done().items():
            if 0 <= i < spec.n_runs:
                counts[status] = counts.get(status, 0) + 1
    outcome = CampaignOutcome(
        folder,
        spec.n_runs,
        counts,
        ran,
        time.perf_counter() - t_start,
        interrupted,
        executor=ex.description if ex is not None else "",
    )
    if interrupted:
        raise CampaignInterrupted(outcome)
    from .report import judge, write_report

    outcome.criteria, outcome.passed = judge(spec, folder)
    if report:
        outcome.report = write_report(spec, folder)
    return outcome


class CampaignInterrupted(KeyboardInterrupt):
    """Raised after a Ctrl-C once the stored runs are safe; ``outcome`` says how many."""

    def __init__(self, outcome: CampaignOutcome) -> None:
        super().__init__(f"interrupted: {sum(outcome.counts.values())} of {outcome.total} runs stored")
        self.outcome = outcome
