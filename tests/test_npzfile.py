"""``mocap_core.npzfile``: the header and skeleton arrays shared by database and model files."""

import numpy as np
import pytest

from mocap_core.errors import DatabaseError, ModelFileError
from mocap_core.npzfile import (header_arrays, read_header, read_npz, read_skeleton,
                                skeleton_arrays)
from mocap_core.skeleton import Skeleton

NAMES = ["Hips", "Spine", "Head", "LeftLeg"]


@pytest.fixture()
def skeleton():
    offsets = np.array([[0, 0, 0], [0, 0.1, 0], [0, 0.3, 0], [0.1, -0.4, 0]])
    return Skeleton(NAMES, [-1, 0, 1, 0], offsets, {2: [0, 0.1, 0], 3: [0, -0.4, 0]})


def _write(tmp_path, arrays):
    path = tmp_path / "file.npz"
    np.savez(path, **arrays)
    return path


def test_header_and_skeleton_round_trip(tmp_path, skeleton):
    arrays = {**header_arrays("mocap-thing", 2, {"a": [1, 2]}),
              **skeleton_arrays(skeleton, "skeleton/")}
    loaded = read_npz(_write(tmp_path, arrays), ModelFileError, "thing file")
    assert read_header("f", loaded, ModelFileError, "thing file", "mocap-thing", 2) == {"a": [1, 2]}
    back = read_skeleton("f", loaded, NAMES, ModelFileError, "thing file", "skeleton/")
    assert back.names == NAMES and np.array_equal(back.parents, skeleton.parents)
    assert np.allclose(back.offsets, skeleton.offsets)
    assert sorted(back.end_sites) == [2, 3] and np.allclose(back.end_sites[3], [0, -0.4, 0])
    with pytest.raises(ModelFileError, match="f: field 'version': thing file version 2 is newer"):
        read_header("f", loaded, ModelFileError, "thing file", "mocap-thing", 1)


def test_bad_skeletons_raise_the_given_error_naming_the_field(skeleton):
    arrays = skeleton_arrays(skeleton)
    arrays["end_site_joints"] = np.array([2, 9], dtype=np.int32)
    with pytest.raises(DatabaseError, match="db: damaged database file: field 'end_site_joints' "
                                            "out of range"):
        read_skeleton("db", arrays, NAMES, DatabaseError, "database file")
    with pytest.raises(DatabaseError, match="db: damaged database file: field 'parents'.*unique"):
        read_skeleton("db", skeleton_arrays(skeleton), ["Hips", "Spine", "Hips", "LeftLeg"],
                      DatabaseError, "database file")
    with pytest.raises(DatabaseError, match=r"field 'parents' has shape \(4,\)"):
        read_skeleton("db", skeleton_arrays(skeleton), NAMES[:3], DatabaseError, "database file")


def test_version_zero_is_refused():
    arrays = header_arrays("mocap-thing", 0, {})
    with pytest.raises(ModelFileError, match="f: field 'version' missing or not a positive"):
        read_header("f", arrays, ModelFileError, "thing file", "mocap-thing", 1)
