"""Shared fixtures: a private compile cache, the shipped robots in both backends, derived test robots.

The compile cache is a fresh temporary folder for the whole session, set in
``os.environ`` when this file is imported (before anything is loaded), so the
tests never read or write the user's ``~/.cache/armgen``; subprocesses started
by the tests inherit it. Each robot is compiled once per session.
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import tempfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

_CACHE_DIR = tempfile.mkdtemp(prefix="armgen-test-cache-")
os.environ["ARMGEN_CACHE_DIR"] = _CACHE_DIR

from armgen.derive.emit import write_tree  # noqa: E402
from armgen.derive.model import RobotModel, load_model  # noqa: E402
from armgen.runtime import Robot, load  # noqa: E402

from tests.helpers import BACKENDS, RANDOM_CASES, ROBOTS, derive_and_build, derive_files, random_case_id  # noqa: E402


def pytest_unconfigure(config: pytest.Config) -> None:
    shutil.rmtree(_CACHE_DIR, ignore_errors=True)


@pytest.fixture(scope="session")
def cache_dir() -> Path:
    """The session's compile cache (``$ARMGEN_CACHE_DIR``)."""
    return Path(_CACHE_DIR)


@pytest.fixture(scope="session")
def shipped_model() -> Callable[[str], RobotModel]:
    """``shipped_model("welding7")``: the model file ``robots/<name>.toml``, loaded."""
    models: dict[str, RobotModel] = {}

    def get(name: str) -> RobotModel:
        if name not in models:
            models[name] = load_model(ROBOTS / f"{name}.toml")
        return models[name]

    return get


@pytest.fixture(scope="session")
def welding7_model(shipped_model: Callable[[str], RobotModel]) -> RobotModel:
    return shipped_model("welding7")


@pytest.fixture(scope="session")
def scara4_model(shipped_model: Callable[[str], RobotModel]) -> RobotModel:
    return shipped_model("scara4")


@pytest.fixture(scope="session")
def puma560_model(shipped_model: Callable[[str], RobotModel]) -> RobotModel:
    return shipped_model("puma560")


@pytest.fixture(scope="session")
def puma560() -> dict[str, Robot]:
    """The shipped puma560 (a 6-DOF arm with offsets), by backend."""
    return {backend: load("puma560", backend=backend) for backend in BACKENDS}


@pytest.fixture(scope="session")
def welding7() -> dict[str, Robot]:
    """The shipped welding7, by backend: ``welding7["c"]``, ``welding7["casadi"]``."""
    return {backend: load("welding7", backend=backend) for backend in BACKENDS}


@pytest.fixture(scope="session")
def scara4() -> dict[str, Robot]:
    """The shipped scara4, by backend: ``scara4["c"]``, ``scara4["casadi"]``."""
    return {backend: load("scara4", backend=backend) for backend in BACKENDS}


class Derived:
    """Derive models into a temporary generated folder and load them: see the ``derived`` fixture."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.loaded: dict[tuple[str, bool], dict[str, Robot]] = {}

    def _folder(self, model: RobotModel, kinematics_only: bool) -> Path:
        return self.root / f"{model.name}-{model.sha256()[:12]}{'-kin' if kinematics_only else ''}"

    def _key(self, model: RobotModel, kinematics_only: bool) -> tuple[str, bool]:
        """A kinematics-only request is served by a full build when one exists."""
        digest = model.sha256()
        return (digest, False) if (digest, False) in self.loaded else (digest, kinematics_only)

    def __call__(self, model: RobotModel, *, kinematics_only: bool = False) -> dict[str, Robot]:
        key = self._key(model, kinematics_only)
        if key not in self.loaded:
            out = self._folder(model, kinematics_only)
            write_tree(derive_files(model, kinematics_only=kinematics_only), out)
            self.loaded[key] = {backend: load(out, backend=backend) for backend in BACKENDS}
        return self.loaded[key]

    def missing(self, models: list[RobotModel], *, kinematics_only: bool = False) -> list[RobotModel]:
        return [m for m in models if self._key(m, kinematics_only) not in self.loaded]

    def prebuild(self, models: list[RobotModel], *, kinematics_only: bool = False) -> None:
        """Derive and compile ``models`` in worker processes, one per core (derivation is CPU-bound
        Python), the biggest first; later calls find them built."""
        todo = {m.sha256(): m for m in self.missing(models, kinematics_only=kinematics_only)}
        if not todo:
            return
        ordered = sorted(todo.values(), key=lambda m: -m.dof)
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(len(ordered), os.cpu_count() or 2), mp_context=context) as pool:
            jobs = [(m, pool.submit(derive_and_build, m, self._folder(m, kinematics_only), kinematics_only))
                    for m in ordered]
            for model, job in jobs:
                out = job.result()
                self.loaded[(model.sha256(), kinematics_only)] = {backend: load(out, backend=backend)
                                                                  for backend in BACKENDS}


@pytest.fixture(scope="session")
def derived(tmp_path_factory: pytest.TempPathFactory) -> Derived:
    """``derived(model, kinematics_only=False)``: derive ``model`` (``derive_model`` + ``write_tree``) into
    a temporary generated folder and load it in both backends -> ``{"c": Robot, "casadi": Robot}``.

    Cached by the model's hash, so each model is derived and compiled once per
    session; a ``kinematics_only`` request (``derive_model(dynamics=False)``)
    reuses a full build when there is one. ``derived.prebuild(models)`` builds
    a list of them in parallel processes. The folder is ``robots[backend].path``.
    """
    return Derived(tmp_path_factory.mktemp("generated"))


def random_case_model(case: tuple[int, str, int]) -> RobotModel:
    """The seeded ``random_model`` of one ``RANDOM_CASES`` entry ``(n, convention, seed)``."""
    from armgen.testing.references import random_model

    n, conv, seed = case
    return random_model(np.random.default_rng(seed), n, conv)


def _random_getter(derived: Derived, kinematics_only: bool) -> Callable[[tuple[int, str, int]], tuple[
        RobotModel, dict[str, Robot]]]:
    def get(case: tuple[int, str, int]) -> tuple[RobotModel, dict[str, Robot]]:
        models = [random_case_model(c) for c in RANDOM_CASES]
        if derived.missing(models, kinematics_only=kinematics_only):
            derived.prebuild(models, kinematics_only=kinematics_only)
        model = random_case_model(case)
        return model, derived(model, kinematics_only=kinematics_only)

    return get


@pytest.fixture(scope="session")
def random_robot(derived: Derived) -> Callable[[tuple[int, str, int]], tuple[RobotModel, dict[str, Robot]]]:
    """``random_robot((n, convention, seed))`` -> (model, robots by backend), fully derived (dynamics too).

    The first call derives every robot of ``RANDOM_CASES``, in parallel processes.
    """
    return _random_getter(derived, kinematics_only=False)


@pytest.fixture(scope="session")
def random_kinematics_robot(derived: Derived) -> Callable[[tuple[int, str, int]], tuple[
        RobotModel, dict[str, Robot]]]:
    """Like ``random_robot``, with kinematics-only builds (or the full ones when already built)."""
    return _random_getter(derived, kinematics_only=True)


ROBOT_CASES = ["welding7", "scara4", "puma560", *RANDOM_CASES]


def _case_id(case: object) -> str:
    return case if isinstance(case, str) else random_case_id(case)  # type: ignore[arg-type]


@pytest.fixture(scope="session", params=ROBOT_CASES, ids=[_case_id(c) for c in ROBOT_CASES])
def robot_case(request: pytest.FixtureRequest) -> tuple[RobotModel, dict[str, Robot]]:
    """(model, robots by backend) for welding7, scara4 and every random robot of ``RANDOM_CASES``
    (seeded ``random_model``: n = 2..8 joints, standard and modified DH), fully derived."""
    case = request.param
    if isinstance(case, str):
        return request.getfixturevalue(f"{case}_model"), request.getfixturevalue(case)
    return request.getfixturevalue("random_robot")(case)


@pytest.fixture(scope="session", params=ROBOT_CASES, ids=[_case_id(c) for c in ROBOT_CASES])
def kin_case(request: pytest.FixtureRequest) -> tuple[RobotModel, dict[str, Robot]]:
    """The robots of ``robot_case`` for the kinematics tests: the random ones built kinematics-only
    (``derive_model(dynamics=False)``) unless a full build exists already in this session."""
    case = request.param
    if isinstance(case, str):
        return request.getfixturevalue(f"{case}_model"), request.getfixturevalue(case)
    return request.getfixturevalue("random_kinematics_robot")(case)
