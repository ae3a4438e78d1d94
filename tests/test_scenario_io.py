"""Scenario files: reading with its checks, the TOML writer, and editing one key of a file."""

import math
import os

import numpy as np
import pytest

import config
import scenario_io
from parameters import ConfigError, tomllib


def one_line(exc) -> str:
    message = str(exc.value)
    assert "\n" not in message
    return message


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------
READS = [
    ("flat", 'robots = 12\ntarget = [7.8, 2.2]\n', {"robots": 12, "target": [7.8, 2.2]}),
    ("description-dropped", 'description = "d"\nrobots = 3\n', {"robots": 3}),
    ("scenario-table", '[scenario]\nrobots = 4\n', {"robots": 4}),
    ("description-beside-table", 'description = "d"\n[scenario]\ndt = 0.02\n', {"dt": 0.02}),
    ("table-with-other-keys", 'robots = 2\n[scenario]\ndt = 0.02\n',
     {"robots": 2, "scenario": {"dt": 0.02}}),
]


@pytest.mark.parametrize("text, expect", [r[1:] for r in READS], ids=[r[0] for r in READS])
def test_read_scenario_gives_the_overrides(tmp_path, text, expect):
    path = tmp_path / "s.toml"
    path.write_text(text)
    assert scenario_io.read_scenario(path) == expect
    assert scenario_io.read_scenario(str(path)) == expect


BAD_FILES = [
    ("empty", b"", "scenario file is empty"),
    ("blank", b"  \n\t\n", "scenario file is empty"),
    ("bad-toml", b"robots = \n", "not valid TOML: "),
    ("not-utf8", b"robots = 3\n\xff\n", "scenario file is not UTF-8 text (byte 11)"),
]


@pytest.mark.parametrize("data, message", [r[1:] for r in BAD_FILES],
                         ids=[r[0] for r in BAD_FILES])
def test_a_bad_scenario_file_is_one_line_naming_it(tmp_path, data, message):
    path = tmp_path / "s.toml"
    path.write_bytes(data)
    with pytest.raises(ConfigError) as err:
        scenario_io.read_scenario(path)
    assert one_line(err).startswith(f"{path}: ") and message in str(err.value)


def test_a_missing_file_a_folder_and_a_device_are_refused(tmp_path):
    with pytest.raises(ConfigError, match=r": cannot read scenario file: No such file"):
        scenario_io.read_scenario(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match=r": cannot read scenario file: it is a directory$"):
        scenario_io.read_scenario(tmp_path)
    with pytest.raises(ConfigError, match=r"^/dev/zero: cannot read scenario file: not a "
                                          r"regular file"):
        scenario_io.read_scenario("/dev/zero")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_is_refused_without_opening_it(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)                   # opening it for reading would block for ever
    with pytest.raises(ConfigError, match="not a regular file"):
        scenario_io.read_scenario(fifo)


def test_a_file_over_the_cap_is_refused_unread(tmp_path):
    path = tmp_path / "big.toml"
    with open(path, "wb") as fh:                       # sparse: costs no disk
        fh.truncate(scenario_io.MAX_SCENARIO_BYTES + 1)
    with pytest.raises(ConfigError, match=rf"is {scenario_io.MAX_SCENARIO_BYTES + 1} bytes, more "
                                          rf"than the {scenario_io.MAX_SCENARIO_BYTES}"):
        scenario_io.read_scenario(path)


def test_a_control_character_in_the_name_is_shown_escaped(tmp_path):
    path = tmp_path / "a\nb.toml"
    path.write_text("")
    with pytest.raises(ConfigError) as err:
        scenario_io.read_scenario(path)
    assert one_line(err).startswith(str(tmp_path / "a\\nb.toml"))


# --------------------------------------------------------------------------------------
# Writing TOML
# --------------------------------------------------------------------------------------
def test_toml_writer_round_trips_simple_values():
    data = {"description": 'a "quoted" name\twith tab\nand a line, \\ \x01 \x7f é',
            "robots": 20, "dt": 0.01, "flag": True, "off": False, "target": [7.8, 2.2],
            "big": 1e-300, "third": 1 / 3, "empty": [],
            "obstacles": [{"rect": [1.0, 2.0, 0.5, 0.25]},
                          {"polygon": [[1.0, 1.0], [2.0, 1.0], [1.5, 2.0]]}] * 3,
            "scenario extra": {"key": "v", "n": [1, 2]}}
    assert tomllib.loads(scenario_io.toml_dumps(data)) == data


def test_toml_values_of_numpy_tuples_and_non_finite_floats():
    text = scenario_io.toml_dumps({"a": np.float64(0.1), "b": np.int64(3), "c": np.bool_(True),
                                   "d": (1, 2), "e": np.array([0.5, 1.5]),
                                   "f": math.inf, "g": -math.inf})
    back = tomllib.loads(text)
    assert back == {"a": 0.1, "b": 3, "c": True, "d": [1, 2], "e": [0.5, 1.5],
                    "f": math.inf, "g": -math.inf}
    assert math.isnan(tomllib.loads(scenario_io.toml_dumps({"n": math.nan}))["n"])


def test_a_long_array_is_written_one_item_per_line():
    route = [[float(i), float(i) + 0.5] for i in range(12)]
    text = scenario_io.toml_dumps({"route": route})
    assert text.startswith("route = [\n    [0.0, 0.5],\n")
    assert tomllib.loads(text) == {"route": route}


def test_what_toml_cannot_hold_is_a_type_error():
    with pytest.raises(TypeError, match="cannot write NoneType None as TOML"):
        scenario_io.toml_value(None)
    with pytest.raises(TypeError, match="nested tables"):
        scenario_io.toml_dumps({"t": {"u": {"v": 1}}})


def test_replace_keeps_comments_and_adds_a_missing_key_before_the_first_table():
    text = ('description = "keep me"\n# a comment that must survive\n'
            'obstacles = [\n    [1, 1, 1, 1],   # trailing ] in a comment\n]\n'
            'target = [7.8, 2.2]  # and this one\n[extra]\nk = 1\n')
    new = scenario_io.replace_toml_key(text, "obstacles", [{"rect": [2.0, 2.0, 1.0, 1.0]}])
    assert "# a comment that must survive" in new and "# and this one" in new
    assert tomllib.loads(new) == {"description": "keep me", "target": [7.8, 2.2],
                                  "obstacles": [{"rect": [2.0, 2.0, 1.0, 1.0]}],
                                  "extra": {"k": 1}}
    added = scenario_io.replace_toml_key(text, "robots", 9)
    assert tomllib.loads(added)["robots"] == 9 and tomllib.loads(added)["extra"] == {"k": 1}
    in_table = scenario_io.replace_toml_key(text, "k", 2, table="extra")
    assert tomllib.loads(in_table)["extra"] == {"k": 2}


# --------------------------------------------------------------------------------------
# Editing one key of a scenario file
# --------------------------------------------------------------------------------------
def test_a_new_file_gets_the_description_and_the_key(tmp_path):
    path = tmp_path / "new.toml"
    assert scenario_io.set_scenario_value(path, "route", ((1, 2), (3, 4)), "made here") is False
    assert tomllib.loads(path.read_text()) == {"description": "made here",
                                               "route": [[1, 2], [3, 4]]}
    assert scenario_io.read_scenario(path) == {"route": [[1, 2], [3, 4]]}
    other = tmp_path / "plain.toml"
    scenario_io.set_scenario_value(other, "robots", 7)
    assert tomllib.loads(other.read_text()) == {"robots": 7}


def test_an_existing_file_keeps_its_comments_and_other_keys(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('# my scenario\nrobots = 5   # few\ndt = 0.01\n')
    assert scenario_io.set_scenario_value(path, "robots", 8) is False
    assert path.read_text() == '# my scenario\nrobots = 8   # few\ndt = 0.01\n'
    assert scenario_io.set_scenario_value(path, "target", (7.5, 2.5)) is False   # a tuple
    assert scenario_io.read_scenario(path) == {"robots": 8, "dt": 0.01, "target": [7.5, 2.5]}
    assert "# my scenario" in path.read_text()


def test_the_value_goes_where_the_files_constants_are(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('description = "d"\n\n[scenario]\nrobots = 5\n')
    scenario_io.set_scenario_value(path, "dt", 0.02)
    assert scenario_io.read_scenario(path) == {"robots": 5, "dt": 0.02}
    assert tomllib.loads(path.read_text())["description"] == "d"


def test_an_edit_that_does_not_read_back_rewrites_the_file_whole(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('# lost\nrobots = 5\nobstacles.a = 1\n')    # a dotted key, not "obstacles ="
    assert scenario_io.set_scenario_value(path, "obstacles", [[1.0, 1.0, 1.0, 1.0]]) is True
    assert tomllib.loads(path.read_text()) == {"robots": 5, "obstacles": [[1.0, 1.0, 1.0, 1.0]]}
    assert "# lost" not in path.read_text()


@pytest.mark.parametrize("setup, message", [
    (lambda p: p.write_text("robots = [\n"), "not valid TOML"),
    (lambda p: p.mkdir(), "it is a directory"),
], ids=["bad-toml", "folder"])
def test_a_file_that_cannot_be_read_is_left_as_it_is(tmp_path, setup, message):
    path = tmp_path / "s.toml"
    setup(path)
    before = path.read_bytes() if path.is_file() else None
    with pytest.raises(ConfigError) as err:
        scenario_io.set_scenario_value(path, "robots", 3)
    assert one_line(err).startswith(f"{path}: ") and message in str(err.value)
    assert (path.read_bytes() if path.is_file() else None) == before
    assert [p.name for p in tmp_path.iterdir()] == ["s.toml"]


def test_a_missing_folder_is_one_line_and_writes_nothing(tmp_path):
    path = tmp_path / "nowhere" / "s.toml"
    with pytest.raises(ConfigError) as err:
        scenario_io.set_scenario_value(path, "robots", 3)
    assert one_line(err).startswith(f"{path}: cannot write the scenario file: directory")
    assert list(tmp_path.iterdir()) == []
