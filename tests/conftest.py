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

    def __call__(self, model: RobotModel, *, kinematics_only: bool = False) -> dict[str, Robot]:
        key = (model.sha256(), kinematics_only)
        if key not in self.loaded:
            out = self._folder(model, kinematics_only)
            write_tree(derive_files(model, kinematics_only=kinematics_only), out)
            self.loaded[key] = {backend: load(out, backend=backend) for backend in BACKENDS}
        return self.loaded[key]

    def prebuild(self, models: list[RobotModel], *, kinematics_only: bool = False) -> None:
        """Derive and compile ``models`` in worker processes, one per core (derivation is CPU-bound
        Python), the biggest first; later calls find them in the compile cache."""
        todo = {m.sha256(): m for m in models if (m.sha256(), kinematics_only) not in self.loaded}
        ordered = sorted(todo.values(), key=lambda m: -m.dof)
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(len(ordered), os.cpu_count() or 2) or 1, mp_context=context) as pool:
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

    Cached by the model's hash (and ``kinematics_only``), so each model is
    derived and compiled once per session; ``derived.prebuild(models)`` does a
    list of them with parallel compiles. The folder is ``robots[backend].path``.
    """
    return Derived(tmp_path_factory.mktemp("generated"))


@pytest.fixture(scope="session")
def random_robot(derived: Derived) -> Callable[[tuple[int, str, int]], tuple[RobotModel, dict[str, Robot]]]:
    """``random_robot((n, convention, seed))`` -> (model, robots by backend), fully derived.

    The first call derives every robot of ``RANDOM_CASES`` (compiling them in parallel).
    """
    from tests.references import random_model

    def model_of(case: tuple[int, str, int]) -> RobotModel:
        n, conv, seed = case
        return random_model(np.random.default_rng(seed), n, conv)

    def get(case: tuple[int, str, int]) -> tuple[RobotModel, dict[str, Robot]]:
        if not derived.loaded:
            derived.prebuild([model_of(c) for c in RANDOM_CASES])
        model = model_of(case)
        return model, derived(model)

    return get


ROBOT_CASES = ["welding7", "scara4", *RANDOM_CASES]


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
