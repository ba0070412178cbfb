"""The argument helpers shared by the command modules (``mocap_core.commands.arguments``)."""

import argparse
from types import SimpleNamespace

import pytest

from mocap_core.commands.arguments import (chosen_options, joint_list, non_negative_float,
                                           positive_float, positive_int, refuse_overwrite,
                                           unit_interval)
from mocap_core.errors import MocapError


@pytest.mark.parametrize("parse, good, bad", [
    (positive_int, {"1": 1, "12": 12}, {"0": "positive integer", "-3": "positive integer",
                                        "1.5": "not an integer"}),
    (positive_float, {"0.5": 0.5, "60": 60.0}, {"0": "positive number", "inf": "positive number",
                                                "nan": "positive number", "x": "not a number"}),
    (non_negative_float, {"0": 0.0, "1e-3": 1e-3}, {"-1": "non-negative", "inf": "non-negative",
                                                    "nan": "non-negative"}),
    (unit_interval, {"0": 0.0, "0.99": 0.99}, {"1": r"\[0, 1\)", "-0.1": "non-negative"}),
])
def test_number_types_accept_their_range_and_refuse_the_rest(parse, good, bad):
    for text, value in good.items():
        assert parse(text) == value
    for text, message in bad.items():
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            parse(text)


def test_joint_list():
    assert joint_list(" Hips, Spine ,,Head") == ["Hips", "Spine", "Head"]
    with pytest.raises(argparse.ArgumentTypeError, match="at least one"):
        joint_list(" , ")


def test_refuse_overwrite(tmp_path):
    path = tmp_path / "out.npz"
    refuse_overwrite(path, force=False)
    path.write_bytes(b"keep")
    refuse_overwrite(path, force=True)
    with pytest.raises(MocapError, match="out.npz: already exists"):
        refuse_overwrite(path, force=False)


def test_chosen_options_maps_given_flags_and_refuses_unknown_ones():
    options = {"clusters": "n_clusters", "rbf_centers": "rbf_centers"}
    args = SimpleNamespace(clusters=3, rbf_centers=None)
    assert chosen_options(args, options, {"n_clusters"}, "train", "x") == {"n_clusters": 3}
    args = SimpleNamespace(clusters=None, rbf_centers=50)
    with pytest.raises(MocapError, match="^train: --rbf-centers does not apply to --method knn$"):
        chosen_options(args, options, {"n_clusters"}, "train", "--method knn")
