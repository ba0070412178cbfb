"""``mocap_core.fileio``: safe writes and the text/JSON reads whose errors name the file."""

import pytest

from mocap_core.errors import SensorFileError
from mocap_core.fileio import check_format, parse_json, read_text, replacing, write_text


def test_write_text_replaces_whole_and_a_failed_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "a.json"
    write_text(path, "old\n")
    write_text(path, "new\n")
    assert path.read_text(encoding="utf-8") == "new\n"
    with pytest.raises(RuntimeError):
        with replacing(path) as partial:
            with open(partial, "w", encoding="utf-8") as handle:
                handle.write("half")
            raise RuntimeError("interrupted")
    assert path.read_text(encoding="utf-8") == "new\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_read_text_names_the_file(tmp_path):
    with pytest.raises(SensorFileError, match="absent.json: cannot read the thing"):
        read_text(tmp_path / "absent.json", SensorFileError, "the thing")
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(SensorFileError, match="binary.json: cannot read the thing"):
        read_text(binary, SensorFileError, "the thing")


def test_parse_json_names_the_source_and_line():
    assert parse_json('{"a": 1}', "x.json", SensorFileError) == {"a": 1}
    with pytest.raises(SensorFileError, match="^x.json:2: not valid JSON"):
        parse_json('{\n"a": }', "x.json", SensorFileError)


@pytest.mark.parametrize("document, message", [
    ([], "not a map file"),
    ({"format": "other", "version": 1}, "not a map file .field 'format' must be 'map'"),
    ({"format": "map"}, "field 'version'"),
    ({"format": "map", "version": True}, "field 'version'"),
    ({"format": "map", "version": 3},
     "field 'version': unsupported version 3 .this program reads up to 2"),
])
def test_check_format(document, message):
    check_format({"format": "map", "version": 2}, "m.json", SensorFileError, "map file", "map", 2)
    with pytest.raises(SensorFileError, match=f"m.json: {message}"):
        check_format(document, "m.json", SensorFileError, "map file", "map", 2)
