"""The toolkit called from several threads at once (pneuforce.threads)."""

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import pneuforce as pf
from pneuforce.analysis.linearize import linearize
from pneuforce.analysis.operating import trim
from pneuforce.model.plant import plant_for

B = pf.load_bench("bertolino2025")
SCENARIOS = [pf.Scenario(pf.Step(final=2000.0, t_step=0.1)),
             pf.Scenario(pf.Chirp(amplitude=500.0, omega0=5.0, omega1=100.0, duration=1.0)),
             pf.Scenario(pf.Constant(2000.0), pf.RodSine(amplitude=0.02, omega=2 * math.pi))]


def _task(k: int):
    bench = B.replace(xi_n=0.3 + 0.01 * (k % 5))
    sim = pf.simulate(bench, SCENARIOS[k % 3], 0.5, dt=1e-3)
    ops = [trim(bench, 100.0 * j + k) for j in range(60)]  # many short calls: the threads meet in the rootfinders
    lin = linearize(plant_for(bench), ops[k % 60])
    return np.asarray(sim["F_m"]), np.array([op.x for op in ops]), np.asarray(lin.sys.A)


def test_simulate_and_trim_on_two_threads_give_what_one_thread_gives():
    """18 simulations (a step, a chirp, a rod sine), 1080 trims and 18 linearisations, run on two threads at
    once, from cold caches, give exactly what one thread gives (IDAS and the Newton rootfinders are
    deterministic). Before the rootfinders were called through per-thread buffers, two threads in the same trim
    rootfinder shared its work memory: a trim reported a failure it did not have, from the other thread's
    statistics, or the interpreter died (a segfault in CasADi's Newton solver); measured in 2 runs of 3 with
    half as many trims."""
    from pneuforce.analysis import dae, operating, simulate

    for f in (simulate._simulator, dae.structure_dae, operating._trim_solver, operating._z_solver):
        f.cache_clear()  # the builders too run from both threads at once
    with ThreadPoolExecutor(max_workers=2) as pool:
        parallel = list(pool.map(_task, range(18)))
    serial = [_task(k) for k in range(18)]
    for one, other in zip(parallel, serial, strict=True):
        for a, b in zip(one, other, strict=True):
            np.testing.assert_array_equal(a, b)


def test_a_process_forked_while_another_thread_builds_can_build():
    """A thread holds the build lock (as while building a plant) when the process forks: the child gets a lock
    of its own and can build (with the parent's lock copied held, it would wait forever; the 10 s timeout
    only bounds a failure)."""
    import os
    import threading

    from pneuforce import threads

    held, release = threading.Event(), threading.Event()

    def builder():
        with threads.BUILD_LOCK:
            held.set()
            release.wait()

    t = threading.Thread(target=builder)
    t.start()
    held.wait()
    try:
        pid = os.fork()
        if pid == 0:  # the child: exit 0 if it can take the lock
            os._exit(0 if threads.BUILD_LOCK.acquire(timeout=10.0) else 1)
        _, status = os.waitpid(pid, 0)
    finally:
        release.set()
        t.join()
    assert os.waitstatus_to_exitcode(status) == 0
