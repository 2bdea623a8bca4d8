"""Where a sweep's cells run: one after another here, or as tasks on a Dask cluster.

An executor takes independent jobs (a picklable function and its arguments, one per
cell) and yields each :class:`Outcome` as the job finishes, in whatever order. A job that
raises is an outcome with its error, never the end of the sweep.

:class:`DaskExecutor` submits every job as one task to Dask's ``distributed`` scheduler:
a :class:`distributed.LocalCluster` of worker processes on this machine, or any cluster
at a scheduler address (``dask scheduler`` / ``dask worker`` by hand, ``dask-jobqueue``
on SLURM or PBS, ``dask-kubernetes``). A worker that dies mid-task loses nothing: the
scheduler runs its tasks again on another worker, and the outcome says it was retried.
``distributed`` is the optional extra ``decoynet[dask]``.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import traceback
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Literal, Protocol

from experiments.errors import ExperimentError

ExecutorName = Literal["local", "dask"]
log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Outcome:
    """What one job gave: its index among the jobs, its value or its error."""

    index: int
    value: Any = None
    error: str | None = None
    retried: bool = False


Job = tuple[Any, ...]


class Executor(Protocol):
    """Runs jobs and yields their outcomes as they finish."""

    def map(self, fn: Callable[..., Any], jobs: Sequence[Job]) -> Iterator[Outcome]:
        """``fn(*job)`` for every job; each outcome as soon as its job is done."""
        ...

    def __enter__(self) -> Executor: ...

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None: ...


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


class LocalExecutor:
    """Every job in this process, one after another, in order."""

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        return None

    def map(self, fn: Callable[..., Any], jobs: Sequence[Job]) -> Iterator[Outcome]:
        for index, job in enumerate(jobs):
            try:
                value = fn(*job)
            except Exception as exc:  # a failed cell is reported; the others still run
                traceback.print_exc()
                yield Outcome(index, error=_error_text(exc))
            else:
                yield Outcome(index, value)


def _distributed() -> Any:
    """Dask's ``distributed``, imported on first use (it is an optional extra; typed Any:
    its API is only partly annotated)."""
    return importlib.import_module("distributed")


def _suspicious(dask_scheduler: Any, keys: list[str]) -> dict[str, int]:
    """On the scheduler: how many times each task was on a worker that died."""
    tasks = dask_scheduler.tasks
    return {k: tasks[k].suspicious for k in keys if k in tasks}


def quiet_dask() -> None:
    """Dask logs every worker's comings and goings: only warnings, unless decoynet itself
    was asked to say more (``-v``)."""
    if not log.isEnabledFor(logging.INFO):
        logging.getLogger("distributed").setLevel(logging.WARNING)


class DaskExecutor:
    """Every job as one task on a Dask cluster.

    Args:
        scheduler: a scheduler address (``tcp://host:8786``); None starts a
            :class:`distributed.LocalCluster` of ``workers`` processes here, closed on exit.
        workers: worker processes of the local cluster (one thread each: a multi-process
            cell starts its own world and decoy processes, and should have a core).
    """

    def __init__(self, scheduler: str | None = None, workers: int = 2) -> None:
        self.scheduler = scheduler
        self.workers = workers
        self._stack = contextlib.ExitStack()
        self._client: Any = None

    def __enter__(self) -> DaskExecutor:
        try:
            distributed = _distributed()
        except ImportError as exc:
            raise ExperimentError(
                "--executor dask needs Dask's distributed scheduler: pip install "
                "'decoynet[dask]' (or pip install 'dask[distributed]')") from exc
        quiet_dask()
        try:
            if self.scheduler is None:
                cluster = self._stack.enter_context(distributed.LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True,
                    dashboard_address=None))
                address: Any = cluster
            else:
                address = self.scheduler
            self._client = self._stack.enter_context(distributed.Client(address))
        except (OSError, TimeoutError) as exc:
            self._stack.close()
            where = self.scheduler or "a local cluster"
            raise ExperimentError(f"cannot reach the Dask scheduler at {where}: {exc}"
                                  ) from exc
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._stack.close()
        self._client = None

    @property
    def dashboard(self) -> str | None:
        """The cluster's dashboard address, if it serves one."""
        link = getattr(self._client, "dashboard_link", None)
        return str(link) if link else None

    def map(self, fn: Callable[..., Any], jobs: Sequence[Job]) -> Iterator[Outcome]:
        distributed = _distributed()
        client = self._client
        if client is None:
            raise RuntimeError("DaskExecutor.map outside its `with` block")
        batch = uuid.uuid4().hex[:8]
        futures = {client.submit(fn, *job, pure=False, key=f"decoynet-{batch}-{i}"): i
                   for i, job in enumerate(jobs)}
        for future in distributed.as_completed(futures):
            index = futures.pop(future)
            retried = client.run_on_scheduler(_suspicious, keys=[future.key])
            again = retried.get(future.key, 0) > 0
            if future.status == "error":
                exc = future.exception()
                yield Outcome(index, error=_error_text(exc), retried=again)
            else:
                yield Outcome(index, future.result(), retried=again)
            future.release()


def executor(name: ExecutorName, scheduler: str | None = None, workers: int = 2) -> Executor:
    """The executor called ``name``."""
    if name == "dask":
        return DaskExecutor(scheduler, workers)
    if scheduler is not None:
        raise ExperimentError("--scheduler is for --executor dask")
    return LocalExecutor()
