"""Where the episodes of a sweep run: one interface over this process, a local process pool and Ray.

Every sweep of the package (``compare``, the paper job's cases and robustness map, ``ida``) hands its tasks
to an :class:`Executor`::

    from dobc_mj.evaluation.executors import make_executor

    with make_executor("local", workers=2) as ex:          # or "serial", "ray", "auto"
        results = ex.map(run_episode, tasks, desc="compare")   # results[i] belongs to tasks[i]

Contract, the same for every backend:

* ``map`` returns the results **in the order of the tasks** whatever order they finish in, and
  ``as_completed`` yields ``(index, result)`` pairs as they finish (for a sweep that writes rows as it goes).
  A task is a picklable value, the function a module-level function: each task's result depends on the task
  only, so the results are bit for bit those of the serial backend.
* a progress bar (tqdm) either way;
* a worker that dies (killed, out of memory, a crash in C) loses no episode: the local pool is rebuilt and
  the unfinished tasks resubmitted, Ray retries the task (``max_retries``); up to ``max_retries`` times;
* the user's controller registrations of this process (:func:`dobc_mj.control.registry.registered_factories`)
  are installed in every worker before its first task, so a controller registered in a script runs anywhere.

Backends register by name (:func:`register_backend`); the built-ins are ``serial``, ``local`` (the default:
``os.cpu_count()`` spawned processes), ``ray`` (``pip install "dobc-mj[ray]"``; a running cluster at
``address``, or a local runtime started for the run) and ``auto`` (Ray when a cluster is reachable, otherwise
the local pool).
"""

from __future__ import annotations

import contextlib
import importlib
import multiprocessing
import os
import pickle
import signal
import sys
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

__all__ = [
    "Executor",
    "SerialExecutor",
    "LocalExecutor",
    "RayExecutor",
    "BACKENDS",
    "DEFAULT_BACKEND",
    "backend_names",
    "make_executor",
    "register_backend",
    "ray_available",
    "RAY_INSTALL_HINT",
]

#: The backend of the CLI and of every sweep when none is named.
DEFAULT_BACKEND = "local"
#: What to run when Ray is asked for and missing.
RAY_INSTALL_HINT = 'pip install "dobc-mj[ray]"  (or: pip install ".[ray]" in a checkout; or pip install ray)'


# ---------------------------------------------------------------------------------------------- set-up
def _install_controllers(registrations: dict) -> None:
    """Worker set-up: the parent's user-registered controllers and controller families (spawned workers start
    clean)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle (no traceback per worker)
    if not registrations:
        return  # nothing to import: a worker stays light until its first task
    from dobc_mj.control.registry import register_controller, register_controller_family

    for name, factory in registrations.get("controllers", {}).items():
        register_controller(name, factory, replace=True)
    for prefix, loader in registrations.get("families", {}).items():
        register_controller_family(prefix, loader, replace=True)


def _init_worker(registrations: dict, preload: tuple) -> None:
    """Local worker set-up: :func:`_install_controllers`, then import ``preload`` (see :meth:`Executor.start`)."""
    _install_controllers(registrations)
    for module in preload:
        importlib.import_module(module)


def _picklable(obj) -> bool:
    try:
        pickle.dumps(obj)
    except Exception:  # noqa: BLE001 - lambdas, closures, local classes: they cannot reach a worker
        return False
    return True


def _user_factories() -> dict:
    """The user's registrations that can travel to a worker process (a lambda or a local function cannot: a
    task naming it fails there as an unknown controller, with the usual message)."""
    from dobc_mj.control.registry import registered_factories, registered_families

    controllers = {k: f for k, f in registered_factories().items() if _picklable(f)}
    families = {k: f for k, f in registered_families().items() if _picklable(f)}
    return {"controllers": controllers, "families": families} if controllers or families else {}


_DONE_SETUPS: set[str] = set()


def _setup_once(token: str, factories: dict) -> None:
    if token not in _DONE_SETUPS:
        _install_controllers(factories)
        _DONE_SETUPS.add(token)


#: Thread pools of the numerical libraries a worker would otherwise size to the whole machine.
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _one_thread_per_worker():
    """Workers started inside see one BLAS/OpenMP thread each (as Ray's workers do), unless the user chose.

    A pool runs one episode per core; a second BLAS thread per worker only competes for the same cores.
    """
    added = [k for k in _THREAD_VARIABLES if k not in os.environ]
    for k in added:
        os.environ[k] = "1"
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def _stop_workers(pool) -> None:
    """End a process pool at once: queued tasks cancelled, running ones stopped (Ctrl-C).

    ``shutdown(cancel_futures=True)`` alone lets every worker finish the tasks already handed to it, and the
    interpreter's exit waits for them (seconds per episode, more than ten seconds seen for the paper job).
    """
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    workers = list((getattr(pool, "_processes", None) or {}).values())  # shutdown() forgets them
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in workers:
        if proc.is_alive():
            proc.terminate()


def _progress(total: int, desc: str, unit: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=not enabled, mininterval=0.5)


# ---------------------------------------------------------------------------------------------- interface
class Executor:
    """Runs ``fn(task)`` for many tasks; see the module docstring for the contract.

    Subclasses implement :meth:`_completed` (yield ``(index, result)`` as tasks finish). Use as a context
    manager (or call :meth:`close`) to release the workers.

    Attributes
    ----------
    name : str
        The backend's registered name.
    workers : int
        How many tasks run at once.
    max_retries : int
        Times a task lost with its worker is run again before the sweep fails.
    """

    name = "executor"

    def __init__(self, workers: int = 1, *, max_retries: int = 3):
        if int(workers) < 1:
            raise ValueError(f"workers must be ≥ 1, got {workers!r}")
        if int(max_retries) < 0:
            raise ValueError(f"max_retries must be ≥ 0, got {max_retries!r}")
        self.workers = int(workers)
        self.max_retries = int(max_retries)
        self._factories = _user_factories()
        self._token = uuid.uuid4().hex

    def as_completed(self, fn: Callable, tasks: Iterable, *, desc: str = "tasks", unit: str = "task",
                     progress: bool = True) -> Iterator[tuple[int, object]]:  # fmt: skip
        """Yield ``(i, fn(tasks[i]))`` in the order the tasks finish, with a progress bar."""
        tasks = list(tasks)
        with _progress(len(tasks), desc, unit, progress) as bar:
            for i, result in self._completed(fn, tasks):
                bar.update(1)
                yield i, result

    def map(self, fn: Callable, tasks: Iterable, *, desc: str = "tasks", unit: str = "task",
            progress: bool = True) -> list:  # fmt: skip
        """``[fn(t) for t in tasks]``, computed by the backend (results in task order)."""
        tasks = list(tasks)
        out = [None] * len(tasks)
        for i, result in self.as_completed(fn, tasks, desc=desc, unit=unit, progress=progress):
            out[i] = result
        return out

    def _completed(self, fn: Callable, tasks: Sequence) -> Iterator[tuple[int, object]]:
        raise NotImplementedError

    def start(self, preload: Sequence[str] = ()) -> "Executor":
        """Start the workers now, each importing the modules ``preload``, without waiting for them: they load
        while this process goes on (a job's first tasks then find them ready). Backends without a start-up
        cost ignore it. Returns the executor."""
        return self

    def close(self) -> None:
        """Release the workers (idempotent)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __repr__(self) -> str:
        return f"{type(self).__name__}(workers={self.workers})"


class SerialExecutor(Executor):
    """Every task in this process, one after the other (debugging, profiling, one-core machines)."""

    name = "serial"

    def __init__(self, workers: int = 1, **kwargs):
        super().__init__(1, **kwargs)

    def _completed(self, fn, tasks):
        for i, task in enumerate(tasks):
            yield i, fn(task)


class LocalExecutor(Executor):
    """A pool of ``workers`` spawned processes on this machine (``workers == 1``: this process).

    Workers are *spawned* (they start clean: no inherited threads or MuJoCo state), so a script that uses
    this backend must run its sweep under ``if __name__ == "__main__":``. The pool is created on first use
    and kept for the executor's lifetime (later sweeps reuse the warm workers). When a worker dies the pool
    is rebuilt and the unfinished tasks are submitted again.
    """

    name = "local"

    def __init__(self, workers: int | None = None, **kwargs):
        super().__init__(max(1, int(os.cpu_count() or 1) if workers is None else int(workers)), **kwargs)
        self._pool: ProcessPoolExecutor | None = None
        self._preload: tuple = ()
        self.restarts = 0

    def _new_pool(self) -> ProcessPoolExecutor:
        ctx = multiprocessing.get_context("spawn")
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx, initializer=_init_worker,
                                   initargs=(self._factories, self._preload))  # fmt: skip

    def start(self, preload: Sequence[str] = ()) -> "LocalExecutor":
        if self.workers <= 1 or self._pool is not None:
            return self
        self._preload = tuple(str(m) for m in preload)
        self._pool = self._new_pool()
        with _one_thread_per_worker():
            for _ in range(self.workers):  # the pool spawns a worker per task while none is idle
                self._pool.submit(os.getpid)
        return self

    def _completed(self, fn, tasks):
        if self.workers <= 1:
            for i, task in enumerate(tasks):
                yield i, fn(task)
            return
        import pickle

        try:  # a function the workers cannot import would fail in the pool's feeder thread, not here
            pickle.dumps(fn)
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise ValueError(f"the local backend runs module-level functions only; {fn!r} cannot be sent to a "
                             f"worker ({exc})") from None
        attempts = [0] * len(tasks)
        todo = list(range(len(tasks)))
        while todo:
            if self._pool is None:
                self._pool = self._new_pool()
            with _one_thread_per_worker():  # workers are spawned while tasks are submitted
                futures = {self._pool.submit(fn, tasks[i]): i for i in todo}
            lost = []
            pending = set(futures)
            while pending:
                try:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                except KeyboardInterrupt:  # the workers ignore SIGINT: stop them now, their results are dropped
                    _stop_workers(self._pool)
                    self._pool = None
                    raise
                for fut in done:
                    i = futures[fut]
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        lost.append(i)
                        continue
                    yield i, result
            if lost:  # a worker died: every task it took down with the pool runs again in a new pool
                self._pool.shutdown(wait=True, cancel_futures=True)
                self._pool = None
                self.restarts += 1
                for i in lost:
                    attempts[i] += 1
                    if attempts[i] > self.max_retries:
                        raise RuntimeError(f"task {i} ({tasks[i]!r}) lost its worker {attempts[i]} times; giving up")
            todo = sorted(lost)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


# ---------------------------------------------------------------------------------------------- Ray
def ray_available() -> bool:
    """True when Ray can be imported."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def _import_ray():
    try:
        import ray
    except ImportError:
        raise RuntimeError(f"the 'ray' backend needs Ray, which is not installed: {RAY_INSTALL_HINT}") from None
    return ray


def _ray_call(token: str, factories: dict, fn: Callable, task):
    _setup_once(token, factories)
    return fn(task)


class RayExecutor(Executor):
    """Tasks as Ray tasks (one CPU each) on a cluster, or on a local Ray runtime started for this executor.

    Parameters
    ----------
    workers : int, optional
        CPUs of the local runtime this executor starts when no cluster is given (default ``os.cpu_count()``);
        ignored when connecting to a cluster (the cluster's CPUs are used).
    address : str, optional
        A running cluster (``"auto"``, ``"ray://host:10001"``, ``"host:6379"``); None starts a local
        runtime (shut down by :meth:`close`).
    max_retries : int
        Ray's task retries when a worker process or node dies.

    Notes
    -----
    Workers import ``dobc_mj`` themselves: on a cluster the package must be installed on every node (or
    shipped with a Ray ``runtime_env``). A local runtime is given this process's ``dobc_mj`` on its path.
    """

    name = "ray"

    def __init__(self, workers: int | None = None, *, address: str | None = None, **kwargs):
        ray = _import_ray()
        cpus = max(1, int(os.cpu_count() or 1) if workers is None else int(workers))
        super().__init__(cpus, **kwargs)
        self._ray = ray
        self._owns_runtime = False
        if not ray.is_initialized():
            if address is None:
                self._local_path_for_workers()
                ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False, configure_logging=False)
                self._owns_runtime = True
            else:
                ray.init(address=address, log_to_driver=False, configure_logging=False)
        if address is not None or not self._owns_runtime:
            self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._remote = ray.remote(num_cpus=1, max_retries=self.max_retries)(_ray_call)
        self._setup = None

    @staticmethod
    def _local_path_for_workers() -> None:
        """Local workers import what this process imports (like spawned processes, which inherit sys.path):
        the same ``dobc_mj`` (a checkout may shadow an install) and the modules of the task functions."""
        import dobc_mj

        root = os.path.dirname(os.path.dirname(os.path.abspath(dobc_mj.__file__)))
        paths = [root] + [os.path.abspath(p) for p in sys.path if p and os.path.isdir(p)]
        paths += [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
        os.environ["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))

    def _completed(self, fn, tasks):
        ray = self._ray
        if self._setup is None:  # the registrations travel once per executor, the function once per sweep
            self._setup = ray.put(self._factories)
        token, factories, fn_ref = self._token, self._setup, ray.put(fn)
        refs = {self._remote.remote(token, factories, fn_ref, task): i for i, task in enumerate(tasks)}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield refs[ref], ray.get(ref)

    def close(self) -> None:
        if self._owns_runtime and self._ray.is_initialized():
            self._ray.shutdown()
            self._owns_runtime = False


# ---------------------------------------------------------------------------------------------- registry
def _auto(workers=None, address=None, **kwargs) -> Executor:
    """Ray when a cluster is reachable (``address``, ``RAY_ADDRESS`` or a cluster started on this machine)."""
    if ray_available():
        ray = _import_ray()
        if ray.is_initialized():
            return RayExecutor(workers, **kwargs)
        try:
            return RayExecutor(workers, address=address or os.environ.get("RAY_ADDRESS") or "auto", **kwargs)
        except (ConnectionError, RuntimeError, ValueError):
            pass
    return LocalExecutor(workers, **kwargs)


def _serial(workers=None, address=None, **kwargs) -> Executor:
    return SerialExecutor(**kwargs)


def _local(workers=None, address=None, **kwargs) -> Executor:
    if address is not None:
        raise ValueError("--address is for the 'ray' and 'auto' backends, not 'local'")
    return LocalExecutor(workers, **kwargs)


def _ray(workers=None, address=None, **kwargs) -> Executor:
    return RayExecutor(workers, address=address, **kwargs)


#: Backend name → factory ``factory(workers=None, address=None, **options) -> Executor``.
BACKENDS: dict[str, Callable[..., Executor]] = {"serial": _serial, "local": _local, "ray": _ray, "auto": _auto}


def register_backend(name: str, factory: Callable[..., Executor], *, replace: bool = False) -> None:
    """Make ``factory(workers=None, address=None, **options)`` available as backend ``name``."""
    key = str(name).strip().lower()
    if not key:
        raise ValueError("a backend name must be a non-empty string")
    if key in BACKENDS and not replace:
        raise ValueError(f"backend {key!r} is already registered (pass replace=True)")
    BACKENDS[key] = factory


def backend_names() -> tuple[str, ...]:
    return tuple(BACKENDS)


def make_executor(backend: str | Executor | None = None, workers: int | None = None, *, address: str | None = None,
                  **options) -> Executor:  # fmt: skip
    """The executor named ``backend`` (an :class:`Executor` passes through; None: :data:`DEFAULT_BACKEND`).

    Raises
    ------
    ValueError
        Unknown backend name, or bad ``workers``.
    RuntimeError
        ``"ray"`` without Ray installed (the message says how to install it).
    """
    if isinstance(backend, Executor):
        return backend
    key = DEFAULT_BACKEND if backend is None else str(backend).strip().lower()
    if key not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    if workers is not None and int(workers) < 1:
        raise ValueError(f"workers must be ≥ 1, got {workers!r}")
    return BACKENDS[key](workers=workers, address=address, **options)
