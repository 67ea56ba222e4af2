"""The compile cache of NLP libraries: problems that differ only in numbers share one library, and a
library that several processes ask for at once is built once (a lock per cache entry)."""

from __future__ import annotations

import multiprocessing
import stat
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import formulations
import solvers
from benchmark.run.simulate import closed_loop
from solvers.base import NOTICE_ENV
from solvers.transcription import cache_lock, jit
from tests_helpers import toy_problem


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """An empty compile cache, the default ``jit=auto`` not switched off, and every real compile counted."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("MIOCP_BENCH_CACHE", str(folder))
    monkeypatch.delenv(jit.ENV, raising=False)
    return folder


def counted_builds(monkeypatch) -> list[Path]:
    """The libraries compiled from now on (``jit._build`` wrapped)."""
    built: list[Path] = []
    build = jit._build

    def counting(source, compiler):
        built.append(source.target)
        return build(source, compiler)

    monkeypatch.setattr(jit, "_build", counting)
    return built


def test_two_seeds_share_one_library_and_give_the_interpreted_solutions(cache, monkeypatch):
    """switched_lq's seeds are other matrices in the same operations: with jit=on the second seed
    loads the library the first one built (one compile), and both closed loops are those of the
    interpreted solver with the numbers in place."""
    built = counted_builds(monkeypatch)
    libraries = []
    for seed in (3, 4):
        problem = formulations.build("switched_lq", seed=seed, n_intervals=6, horizon_s=1.2)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            compiled = solvers.get("sur")(jit="on", nlp="fatrop").compile(problem)
        interpreted = solvers.get("sur")(jit="off", nlp="fatrop").compile(problem)
        assert compiled.mpc.jit_compiled and compiled.mpc.constants.size > 0
        assert interpreted.mpc.constants.size == 0  # interpreted: the numbers stay in place
        libraries.append(compiled.mpc.parts[0]._library)
        a, b = closed_loop(problem, compiled), closed_loop(problem, interpreted)
        np.testing.assert_array_equal(a.w, b.w)
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.w_rel, b.w_rel, rtol=0, atol=1e-12)
    assert libraries[0] == libraries[1] and built == [libraries[0]]
    assert sorted(p.name for p in cache.glob("*.so")) == [libraries[0].name]


def test_numbers_are_lifted_only_when_the_nlp_may_be_compiled(cache, monkeypatch):
    """jit=off, $MIOCP_BENCH_JIT=off, no compiler, or an NLP that jit=auto would clearly decline:
    the numbers stay in place (lifting costs interpreted solves time); auto on a small NLP lifts."""
    problem = toy_problem()
    sur = solvers.get("sur")
    assert jit.may_compile("auto", [problem]) and jit.may_compile("on", [problem])
    assert not jit.may_compile("off", [problem])
    with monkeypatch.context() as m:
        m.setattr(jit, "AUTO_MAX_INSTRUCTIONS", jit.instructions_estimate(problem))  # 1.5 x the estimate above it
        assert not jit.may_compile("auto", [problem]) and jit.may_compile("on", [problem])
        compiled = sur(nlp="fatrop").compile(problem)
        assert compiled.mpc.constants.size == 0 and not compiled.mpc.jit_compiled
    with monkeypatch.context() as m:
        m.setattr(jit, "c_compiler", lambda: None)
        assert not jit.may_compile("on", [problem])
    monkeypatch.setenv(jit.ENV, "off")
    assert not jit.may_compile("auto", [problem]) and jit.may_compile("on", [problem])
    assert sur(nlp="fatrop").compile(problem).mpc.constants.size == 0
    assert not cache.exists()


def test_the_estimate_is_below_the_real_size_of_the_nlp_functions():
    """:func:`jit.instructions_estimate` (one interval, times N) is a lower bound of the compiled
    functions' size, and within a small factor of it."""
    from solvers.transcription.nlp import RelaxedNlp

    for problem in (formulations.build("switched_lq"), toy_problem(n_intervals=30), formulations.build("fuller")):
        estimate = jit.instructions_estimate(problem)
        real = jit.n_instructions(RelaxedNlp(problem, solver="fatrop").solver)
        assert estimate <= real <= 5 * estimate


# --------------------------------------------------------------------------- one build per cache entry
def _source(tmp_path: Path) -> jit._Source:
    return jit._Source(tmp_path / "nlp.c", tmp_path / "cache" / "miocp_test_0123.so")


def test_a_library_built_while_waiting_for_its_lock_is_loaded_not_built_again(tmp_path, monkeypatch):
    source = _source(tmp_path)
    built = []
    monkeypatch.setattr(jit, "_build", lambda src, compiler: built.append(src) or "")
    with ThreadPoolExecutor(1) as pool:
        with cache_lock.entry_lock(source.target, timeout_s=5.0) as held:
            assert held
            waiting = pool.submit(jit._build_entry, source, "cc")
            time.sleep(0.3)
            assert not waiting.done()  # it waits for the lock
            source.target.write_bytes(b"built by the holder")
        assert waiting.result(timeout=30) == ("", False)
    assert built == []
    source.target.unlink()
    assert jit._build_entry(source, "cc") == ("", True) and built == [source]


def test_a_waiter_gives_up_on_a_lock_held_too_long_and_builds_itself(tmp_path, monkeypatch):
    source = _source(tmp_path)
    built = []
    monkeypatch.setattr(jit, "_build", lambda src, compiler: built.append(src) or "")
    monkeypatch.setattr(jit, "LOCK_WAIT_S", 0.2)
    with cache_lock.entry_lock(source.target, timeout_s=5.0) as held:
        assert held
        with cache_lock.entry_lock(source.target, timeout_s=0.1) as second:
            assert not second
        assert jit._build_entry(source, "cc") == ("", True) and built == [source]


def _compile_tiny(barrier, results) -> None:
    """In a fresh process: a tiny NLP's library, asked for at the same moment as the other process."""
    x = ca.SX.sym("x", 2)
    solver = ca.nlpsol("tiny", "ipopt", {"x": x, "f": ca.sumsqr(x - ca.DM([1.0, 2.0]))}, {"print_time": False})
    barrier.wait(timeout=120)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            results.put([str(p) for p in jit.compiled_libraries([solver], ["miocp_tiny"])])
    except Exception as exc:  # noqa: BLE001 - reported to the test, which fails on it
        results.put([f"{type(exc).__name__}: {exc}"])


def test_two_processes_asking_for_one_missing_library_build_it_once(tmp_path, monkeypatch):
    """Two spawned processes ask for the same missing library at once; the C compiler ($CC, a
    script that logs each call, waits a second and runs the real compiler) is run once, both get
    the library, and only one says it compiled it (the other loaded what the first built)."""
    gcc = jit.c_compiler()
    assert gcc is not None, "these tests need a C compiler (gcc or $CC)"
    calls = tmp_path / "calls.log"
    wrapper = tmp_path / "cc.sh"
    wrapper.write_text(f'#!/bin/sh\necho "$$" >> "{calls}"\nsleep 1\nexec "{gcc}" "$@"\n')
    wrapper.chmod(wrapper.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("CC", str(wrapper))
    monkeypatch.setenv("MIOCP_BENCH_CACHE", str(tmp_path / "cache"))
    notices = tmp_path / "notices.txt"
    monkeypatch.setenv(NOTICE_ENV, str(notices))
    context = multiprocessing.get_context("spawn")
    barrier, results = context.Barrier(2), context.Queue()
    workers = [context.Process(target=_compile_tiny, args=(barrier, results)) for _ in range(2)]
    for worker in workers:
        worker.start()
    libraries = [results.get(timeout=300) for _ in workers]
    for worker in workers:
        worker.join(timeout=60)
        assert worker.exitcode == 0
    assert libraries[0] == libraries[1] and Path(libraries[0][0]).is_file()
    assert len(calls.read_text().split()) == 1
    said = notices.read_text().splitlines()
    assert sum(line.startswith("compiled to C in") for line in said) == 1, said
