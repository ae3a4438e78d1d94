"""Obstacle authoring: validation messages, saving obstacles, mouse capture with synthetic events."""

import re

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backend_bases import KeyEvent, MouseButton, MouseEvent  # noqa: E402

import config  # noqa: E402
import obstacles as ob  # noqa: E402
import scenario_io  # noqa: E402
from parameters import tomllib  # noqa: E402
from obstacles import ObstacleEditor, ObstacleError  # noqa: E402

ARENA = (0.0, 10.0, 0.0, 10.0)
START = (0.4, 4.4, 6.4, 9.6)
TARGET = (7.8, 2.2)


# --------------------------------------------------------------------------------------
# Validation messages name the obstacle and say what is wrong
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("polygons, message", [
    ([[(1, 1), (3, 3), (3, 1), (1, 3)]], r"obstacles\[0\]: polygon is self-intersecting"),
    ([[(1, 1), (2, 2)]], r"obstacles\[0\]: a polygon needs at least 3 vertices, got 2"),
    ([[(1, 1), (2, 1), (2, 2)], [(8, 8), (11, 8), (11, 9)]],
     r"obstacles\[1\]: polygon lies \(partly\) outside the arena"),
    ([[(1, 1), (3, 1), (3, 3), (1, 3)], [(2, 2), (4, 2), (4, 4), (2, 4)]],
     r"obstacles\[1\]: overlaps or touches obstacles\[0\]"),
    ([[(7, 1), (9, 1), (9, 3), (7, 3)]], r"obstacles\[0\]: covers the target"),
    ([[(0.2, 6.2), (4.6, 6.2), (4.6, 9.8), (0.2, 9.8)]], r"cover the whole start region"),
])
def test_validation_messages(polygons, message):
    with pytest.raises(ObstacleError, match=message):
        ob.validate_obstacles(polygons, ARENA, START, TARGET, radius=0.105)


# --------------------------------------------------------------------------------------
# Saving obstacles to a scenario file (the TOML writer is tested in test_scenario_io.py)
# --------------------------------------------------------------------------------------
def test_replace_keeps_comments_and_other_keys(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('description = "keep me"\n# a comment that must survive\n'
                    'obstacles = [\n    [1, 1, 1, 1],   # trailing ] in a comment\n]\n'
                    'target = [7.8, 2.2]  # and this one\n')
    ob.save_scenario_obstacles(str(path), [{"rect": [2.0, 2.0, 1.0, 1.0]}])
    text = path.read_text()
    assert "# a comment that must survive" in text and "# and this one" in text
    data = tomllib.loads(text)
    assert data == {"description": "keep me", "target": [7.8, 2.2],
                    "obstacles": [{"rect": [2.0, 2.0, 1.0, 1.0]}]}


def test_save_adds_missing_key_inside_a_scenario_table(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[scenario]\ndescription = "tabled"\nrobots = 5\n')
    ob.save_scenario_obstacles(str(path), [[(1, 1), (2, 1), (2, 2)]])
    data = tomllib.loads(path.read_text())
    assert data == {"scenario": {"description": "tabled", "robots": 5,
                                 "obstacles": [{"polygon": [[1.0, 1.0], [2.0, 1.0], [2.0, 2.0]]}]}}
    cfg = config.load_config(str(path))
    assert cfg.obstacles == (((1.0, 1.0), (2.0, 1.0), (2.0, 2.0)),)


def test_save_beside_a_description_goes_into_the_scenario_table(tmp_path):
    """A description above a [scenario] table: the obstacles join the table, where
    the file's other constants are, and the file still loads."""
    path = tmp_path / "s.toml"
    path.write_text('description = "d"\n\n[scenario]\nrobots = 5\n')
    note = ob.save_scenario_obstacles(str(path), [[1.0, 1.0, 1.0, 1.0]])
    assert note == f"saved 1 obstacle to {path}"
    assert tomllib.loads(path.read_text()) == {
        "description": "d", "scenario": {"robots": 5,
                                         "obstacles": [{"rect": [1.0, 1.0, 1.0, 1.0]}]}}
    cfg = config.load_config(str(path))
    assert cfg.robots == 5 and cfg.obstacles == (((1.0, 1.0), (2.0, 1.0), (2.0, 2.0),
                                                  (1.0, 2.0)),)


# --------------------------------------------------------------------------------------
# Mouse capture with synthetic events
# --------------------------------------------------------------------------------------
class Driver:
    """Feeds synthetic mouse and key events through the canvas callbacks."""

    def __init__(self, editor):
        self.editor = editor
        self.ax = editor.ax
        self.canvas = editor.ax.figure.canvas
        self.canvas.draw()                       # final axes position (equal aspect)

    def click(self, x, y, button=MouseButton.LEFT):
        px, py = self.ax.transData.transform((x, y))
        event = MouseEvent("button_press_event", self.canvas, px, py, button=button)
        self.canvas.callbacks.process("button_press_event", event)

    def key(self, key):
        event = KeyEvent("key_press_event", self.canvas, key, x=0, y=0)
        self.canvas.callbacks.process("key_press_event", event)


def make_editor(path, obstacles=(), snap=0.01):
    fig, ax = plt.subplots(figsize=(6, 6), dpi=100)
    editor = ObstacleEditor(ax, ARENA, obstacles, str(path), START, TARGET, 0.105, snap,
                            echo=None)
    return editor, Driver(editor)


def test_clicks_enter_and_w_write_the_polygon(tmp_path):
    path = tmp_path / "drawn.toml"
    path.write_text('description = "drawn here"\nrobots = 12\n'
                    'obstacles = [{rect = [1.0, 1.0, 1.0, 1.0]}]\n')
    editor, drive = make_editor(path, scenario_io.read_scenario(str(path))["obstacles"])
    for x, y in [(5.0, 5.0), (6.0, 5.0), (9.9, 9.9), (6.5, 6.0)]:
        drive.click(x, y)
    drive.click(5.5, 5.5, button=MouseButton.RIGHT)  # removes (6.5, 6.0)
    drive.click(5.5, 5.5, button=MouseButton.RIGHT)  # removes (9.9, 9.9)
    drive.click(6.0, 6.0)
    drive.click(5.0, 6.0)
    assert editor.vertices == [(5.0, 5.0), (6.0, 5.0), (6.0, 6.0), (5.0, 6.0)]
    drive.key("enter")
    assert editor.vertices == [] and len(editor.specs) == 2
    drive.key("w")
    cfg = config.load_config(str(path))
    assert cfg.robots == 12
    assert cfg.obstacles[1] == ((5.0, 5.0), (6.0, 5.0), (6.0, 6.0), (5.0, 6.0))
    assert cfg.obstacles[0] == ((1.0, 1.0), (2.0, 1.0), (2.0, 2.0), (1.0, 2.0))
    raw = tomllib.loads(path.read_text())
    assert raw["description"] == "drawn here"
    assert raw["obstacles"][1] == {"polygon": [[5.0, 5.0], [6.0, 5.0], [6.0, 6.0], [5.0, 6.0]]}


def test_rectangle_mode_takes_two_corners(tmp_path):
    path = tmp_path / "new.toml"                 # does not exist yet
    editor, drive = make_editor(path)
    drive.key("r")
    assert editor.rect_mode
    drive.click(6.2, 7.5)
    drive.click(5.0, 6.0)
    drive.key("w")
    raw = tomllib.loads(path.read_text())
    assert raw["obstacles"] == [{"rect": [5.0, 6.0, 1.2, 1.5]}]
    assert "description" in raw
    cfg = config.load_config(str(path))
    np.testing.assert_allclose(cfg.obstacles[0], [(5, 6), (6.2, 6), (6.2, 7.5), (5, 7.5)])


@pytest.mark.parametrize("clicks, message", [
    ([(2, 2), (4, 4), (4, 2), (2, 4)], "polygon is self-intersecting"),
    ([(2, 2), (4, 4)], "at least 3 vertices"),
    ([(0.5, 0.5), (1.5, 0.5), (1.0, 1.5)], r"overlaps or touches obstacles\[0\]"),
    ([(7.0, 1.5), (8.5, 1.5), (8.0, 3.0)], "covers the target"),
])
def test_invalid_polygons_are_refused_with_a_message(tmp_path, clicks, message):
    path = tmp_path / "s.toml"
    path.write_text('obstacles = [[0.2, 0.2, 1.0, 1.0]]\n')
    before = config.load_config(str(path)).obstacles
    editor, drive = make_editor(path, [[0.2, 0.2, 1.0, 1.0]])
    for x, y in clicks:
        drive.click(x, y)
    drive.key("enter")
    assert editor.message.startswith("refused: obstacles[1]: ")
    assert re.search(message, editor.message)
    assert len(editor.specs) == 1 and editor.vertices   # kept, to be fixed
    drive.key("w")
    assert config.load_config(str(path)).obstacles == before      # nothing new saved


@pytest.mark.parametrize("spoil, message", [
    (lambda path: path.write_text("obstacles = [\n"), "not valid TOML"),
    (lambda path: path.write_bytes(b"robots = 5\n\xff\n"), "not UTF-8 text"),
    (lambda path: (path.unlink(), path.mkdir()), "it is a directory"),
], ids=["bad-toml", "not-utf8", "folder"])
def test_a_file_spoilt_while_drawing_is_not_saved_and_says_why(tmp_path, spoil, message):
    """``w`` after the file was broken behind the editor's back: a message, no crash,
    and the file as it was."""
    path = tmp_path / "s.toml"
    path.write_text("robots = 5\n")
    editor, drive = make_editor(path)
    drive.key("r")
    drive.click(5.0, 5.0)
    drive.click(6.0, 6.0)
    spoil(path)
    before = path.read_bytes() if path.is_file() else None
    drive.key("w")
    assert editor.message.startswith(f"not saved: {path}: ") and message in editor.message
    assert not editor.saved
    assert (path.read_bytes() if path.is_file() else None) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]   # no partial file


def test_escape_quits_and_disconnects(tmp_path):
    editor, drive = make_editor(tmp_path / "s.toml")
    fig = editor.ax.figure
    drive.key("escape")
    assert editor.closed and not plt.fignum_exists(fig.number)
    drive.click(5, 5)
    assert editor.vertices == []


def test_clicks_outside_the_axes_are_ignored(tmp_path):
    editor, drive = make_editor(tmp_path / "s.toml")
    event = MouseEvent("button_press_event", drive.canvas, 1, 1, button=MouseButton.LEFT)
    drive.canvas.callbacks.process("button_press_event", event)
    assert editor.vertices == []


def test_draw_without_a_display_is_a_clear_error(tmp_path, capsys):
    assert ob._main(["--draw", str(tmp_path / "s.toml")]) == 2
    assert "needs an interactive display" in capsys.readouterr().err
