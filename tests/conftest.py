"""Shared fixtures: a private compile cache, the shipped robots in both backends, derived test robots.

The compile cache is a fresh temporary folder for the whole session, set in
``os.environ`` when this file is imported (before anything is loaded), so the
tests never read or write the user's ``~/.cache/armgen``; subprocesses started
by the tests inherit it. Each robot is compiled once per session.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

_CACHE_DIR = tempfile.mkdtemp(prefix="armgen-test-cache-")
os.environ["ARMGEN_CACHE_DIR"] = _CACHE_DIR

from armgen.derive.emit import write_tree  # noqa: E402
from armgen.derive.model import RobotModel, load_model  # noqa: E402
from armgen.derive.pipeline import derive_model  # noqa: E402
from armgen.runtime import Robot, load  # noqa: E402

from tests.helpers import BACKENDS, RANDOM_CASES, ROBOTS, random_case_id  # noqa: E402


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


@pytest.fixture(scope="session")
def derived(tmp_path_factory: pytest.TempPathFactory) -> Callable[[RobotModel], dict[str, Robot]]:
    """``derived(model)``: derive ``model`` into a temporary generated folder and load it in both backends.

    Cached by the model's hash, so each model is derived and compiled once per
    session. The generated folder is ``robots[backend].path``.
    """
    root = tmp_path_factory.mktemp("generated")
    loaded: dict[str, dict[str, Robot]] = {}

    def get(model: RobotModel) -> dict[str, Robot]:
        key = model.sha256()
        if key not in loaded:
            out = root / f"{model.name}-{key[:12]}"
            write_tree(derive_model(model), out)
            loaded[key] = {backend: load(out, backend=backend) for backend in BACKENDS}
        return loaded[key]

    return get


@pytest.fixture(scope="session")
def random_robot(derived: Callable[[RobotModel], dict[str, Robot]]) -> Callable[[tuple[int, str, int]], tuple[
        RobotModel, dict[str, Robot]]]:
    """``random_robot((n, convention, seed))`` -> (model, robots by backend), derived once per session."""
    from tests.references import random_model

    def get(case: tuple[int, str, int]) -> tuple[RobotModel, dict[str, Robot]]:
        n, conv, seed = case
        model = random_model(np.random.default_rng(seed), n, conv)
        return model, derived(model)

    return get



ROBOT_CASES = ["welding7", "scara4", *RANDOM_CASES]


def _case_id(case: object) -> str:
    return case if isinstance(case, str) else random_case_id(case)  # type: ignore[arg-type]


@pytest.fixture(scope="session", params=ROBOT_CASES, ids=[_case_id(c) for c in ROBOT_CASES])
def robot_case(request: pytest.FixtureRequest) -> tuple[RobotModel, dict[str, Robot]]:
    """(model, robots by backend) for welding7, scara4 and every random robot of ``RANDOM_CASES``."""
    case = request.param
    if isinstance(case, str):
        return request.getfixturevalue(f"{case}_model"), request.getfixturevalue(case)
    return request.getfixturevalue("random_robot")(case)
