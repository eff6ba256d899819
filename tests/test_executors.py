"""The executor seam: every backend returns the same results in task order, retries the episodes of a worker
that died, installs the user's controllers in its workers, and compare on Ray equals compare on the pool."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from dobc_mj.evaluation import executors as ex
from dobc_mj.evaluation.compare import run_suite

ray_installed = pytest.mark.skipif(not ex.ray_available(),
                                   reason='Ray is an optional extra: pip install ".[ray]"')  # fmt: skip


def square(x):
    return x * x


def die_once(task):
    """Kill this worker process the first time ``task`` is seen (a marker file remembers), then succeed."""
    folder, x = task
    marker = Path(folder) / f"died_{x}"
    if x == 2 and not marker.exists():
        marker.write_text(str(os.getpid()))
        os._exit(9)  # like a SIGKILL / OOM kill: no exception, no clean-up
    return x * 10


def test_backends_are_registered_and_bad_names_are_refused():
    assert {"serial", "local", "ray", "auto"} <= set(ex.backend_names())
    with pytest.raises(ValueError, match="unknown backend 'cluster'"):
        ex.make_executor("cluster")
    with pytest.raises(ValueError, match="workers must be"):
        ex.make_executor("local", 0)
    with pytest.raises(ValueError, match="--address is for"):
        ex.make_executor("local", 2, address="auto")


def test_ray_missing_is_a_clear_error(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("no ray here")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    assert not ex.ray_available()
    with pytest.raises(RuntimeError, match=r"pip install .*dobc-mj\[ray\]"):
        ex.make_executor("ray", 2)
    assert isinstance(ex.make_executor("auto", 2), ex.LocalExecutor)  # auto falls back to the local pool


def test_serial_and_local_give_the_same_results_in_task_order():
    tasks = list(range(23))
    with ex.make_executor("serial") as s, ex.make_executor("local", 2) as p:
        want = s.map(square, tasks, progress=False)
        got = p.map(square, tasks, progress=False)
        again = p.map(math.sqrt, want, progress=False)  # the pool is kept and reused
        seen = sorted(i for i, _ in p.as_completed(square, tasks, progress=False))
    assert want == got == [x * x for x in tasks]
    assert again == [float(x) for x in tasks]
    assert seen == tasks


def test_local_pool_retries_the_episodes_of_a_killed_worker(tmp_path):
    tasks = [(str(tmp_path), x) for x in range(6)]
    with ex.LocalExecutor(2) as pool:
        got = pool.map(die_once, tasks, progress=False)
        assert pool.restarts >= 1
    assert got == [x * 10 for x in range(6)]
    assert (tmp_path / "died_2").exists()  # the worker really died once


def test_a_task_that_always_kills_its_worker_fails_after_the_retries(tmp_path):
    with ex.LocalExecutor(2, max_retries=1) as pool:
        with pytest.raises(RuntimeError, match="lost its worker 2 times"):
            pool.map(os._exit, [3], progress=False)


@pytest.fixture(scope="module")
def ray_runtime():
    if not ex.ray_available():
        pytest.skip('Ray is an optional extra: pip install ".[ray]"')
    executor = ex.make_executor("ray", 2)
    yield executor
    executor.close()


@pytest.mark.ray
@ray_installed
def test_ray_retries_the_episodes_of_a_killed_worker(ray_runtime, tmp_path):
    tasks = [(str(tmp_path), x) for x in range(4)]
    assert ray_runtime.map(die_once, tasks, progress=False) == [0, 10, 20, 30]
    assert (tmp_path / "died_2").exists()


@pytest.mark.ray
@ray_installed
def test_compare_on_ray_equals_the_local_pool_exactly(ray_runtime):
    kwargs = dict(records=("elcentro",), perturbations=("nominal",), duration=2.0, progress=False)
    local = run_suite(["lqr", "dobc-tsmc"], workers=1, backend="local", **kwargs)  # in this process
    on_ray = run_suite(["lqr", "dobc-tsmc"], backend=ray_runtime, **kwargs)
    drop = {"wall_time_s"}  # the only column that is not a result
    strip = [[(k, v) for k, v in r.items() if k not in drop] for r in local]
    assert [[(k, v) for k, v in r.items() if k not in drop] for r in on_ray] == strip
    assert all(r["status"] == "ok" for r in local) and local[0]["J1"] < 1


def test_a_function_the_workers_cannot_import_is_a_clear_error():
    with ex.LocalExecutor(2) as pool:
        with pytest.raises(ValueError, match="module-level functions only"):
            pool.map(lambda x: x, [1, 2], progress=False)


def test_ctrl_c_stops_the_workers_at_once():
    """An interrupt while the pool works ends its workers, not after their tasks (here 60 s each)."""
    import signal
    import threading
    import time

    with ex.LocalExecutor(2) as pool:
        pool.start()
        workers = list(pool._pool._processes.values())
        threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT)).start()
        with pytest.raises(KeyboardInterrupt):
            pool.map(time.sleep, [60] * 4, progress=False)
        deadline = time.monotonic() + 20  # the pool's manager thread may be reaping them too: poll
        while any(p.exitcode is None for p in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert [p.exitcode for p in workers] == [-signal.SIGTERM] * 2
        assert pool.map(square, [4], progress=False) == [16]  # a new pool serves the next call


def loaded(module):
    import sys

    return os.getpid(), module in sys.modules


def test_start_spawns_every_worker_with_its_preloaded_modules():
    """``start(preload=...)`` spawns the workers at once; each has imported the modules before its first task."""
    with ex.make_executor("local", 2) as pool:
        pool.start(preload=("colorsys",))  # a module nothing else here imports
        out = pool.map(loaded, ["colorsys"] * 8, progress=False)
        assert all(has for _, has in out)
        assert pool.map(loaded, ["wave"], progress=False)[0][1] is False  # nothing else came along
    assert ex.make_executor("serial").start(preload=("json",)).map(square, [3], progress=False) == [9]
