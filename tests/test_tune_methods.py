"""scripts/tune_methods.py's scoring: frame by frame as Live, or each take solved as a whole
(``--offline``, as ``synthesize`` and ``evaluate`` solve it), on real takes and real models."""

import importlib.util

import numpy as np
import pytest

from conftest import REPO_ROOT, embedded_takes
from mocap_core import (body_angle_error, create_model, fit_package, joint_angle_error,
                        root_column, solve_take)


def tune_methods():
    spec = importlib.util.spec_from_file_location("tune_methods",
                                                  REPO_ROOT / "scripts" / "tune_methods.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def protocol(take_database):
    database = take_database("09_03", "02_01")
    return database, tune_methods().held_out_sets(database, embedded_takes("08_03"), [2001])


def test_offline_scores_the_offline_solve_of_each_take(protocol):
    database, sets = protocol
    script = tune_methods()
    model = create_model("match").fit(database)
    package = fit_package("match", database)
    offline = script.score(model, database, sets, offline=True)
    live = script.score(model, database, sets)
    _, readings, truth = sets[0]
    solved = solve_take(package, readings)
    assert solved.solve == "offline"
    expected = body_angle_error(joint_angle_error(solved.poses, truth),
                                root_column(database.skeleton, database.joint_names))
    np.testing.assert_allclose(offline["errors"][0], expected, atol=1e-6)  # degrees
    assert not np.allclose(offline["errors"][0], live["errors"][0], atol=0.1)
    assert len(offline["step_ms"]) == 1 and len(live["step_ms"]) == len(readings)


def test_a_method_without_an_offline_solve_scores_as_live(protocol):
    database, sets = protocol
    script = tune_methods()
    model = create_model("knn").fit(database)
    offline = script.score(model, database, sets, offline=True)
    live = script.score(model, database, sets)
    np.testing.assert_allclose(offline["errors"][0], live["errors"][0], atol=1e-6)  # degrees
