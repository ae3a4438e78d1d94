"""One entry per parameter: config.py's annotated constants are the schema.

From one ``NAME: "kind [range] | doc" = default`` line follow the Config field, the
checks of every value, scenario files and ``--set``, and the README's parameter table.
"""

import os
import re
import subprocess
import sys

import pytest

import config
import parameters
from parameters import SCHEMA, ConfigError, Parameter, parse_spec

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_every_annotated_constant_is_a_config_field_with_its_default():
    cfg = config.load_config()
    assert list(SCHEMA) == [name.lower() for name in config.__annotations__]
    for name, p in SCHEMA.items():
        assert p.doc, name
        assert getattr(cfg, name) == parameters._coerce(name, getattr(config, name.upper()), None)


@pytest.mark.parametrize("spec, expected", [
    ("int > 0 | n", dict(kind="int", low=0.0, low_open=True, high=None)),
    ("m >= 0 | d", dict(kind="m", unit="m", low=0.0, low_open=False)),
    ("float in (0, 1] | f", dict(kind="float", low=0.0, low_open=True, high=1.0)),
    ("one of a, b | c", dict(kind="choice", choices=("a", "b"))),
    ("box | b", dict(kind="box", unit="m")),
    ("moving obstacles | m", dict(kind="moving obstacles")),
])
def test_specs_parse(spec, expected):
    p = parse_spec("x", spec, None)
    for key, value in expected.items():
        assert getattr(p, key) == value, key


@pytest.mark.parametrize("spec", ["int > 0", "inch > 0 | x", "float < 3 | x", "m > zero | x"])
def test_a_bad_annotation_names_the_constant(spec):
    with pytest.raises(ConfigError, match="config.py: KNOB"):
        parse_spec("knob", spec, 1.0)


def _below(p: Parameter):
    return p.low if p.low_open else p.low - 1


@pytest.mark.parametrize("name", [n for n, p in SCHEMA.items() if p.low is not None])
def test_every_range_is_checked(name):
    p = SCHEMA[name]
    value = _below(p) if p.kind != "int" else int(_below(p))
    with pytest.raises(ConfigError, match=rf"--set {name}: {name}: must be {re.escape(p.range_text)}"):
        config.load_config(sets=[f"{name}={value}"])
    if p.high is not None:
        with pytest.raises(ConfigError, match=f"{name}: must be"):
            config.load_config(sets=[f"{name}={p.high + 1}"])


@pytest.mark.parametrize("name", [n for n, p in SCHEMA.items()
                                  if p.kind in parameters.NUMBER_KINDS])
def test_every_number_refuses_text(name):
    with pytest.raises(ConfigError, match=f"--set {name}: {name}: expected an? (integer|number)"):
        config.load_config(sets=[f"{name}=abc"])


@pytest.mark.parametrize("name", [n for n, p in SCHEMA.items() if p.kind == "choice"])
def test_every_choice_refuses_other_names(name):
    with pytest.raises(ConfigError, match=f"{name}: unknown .*; choose one of "
                                          f"{', '.join(SCHEMA[name].choices)}"):
        config.load_config(sets=[f"{name}=nonesuch"])


def test_the_readme_holds_the_generated_parameter_table():
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as fh:
        readme = fh.read()
    assert parameters.markdown_table() in readme, "run python parameters.py, paste into README"


def test_a_new_entry_is_a_parameter_everywhere(tmp_path):
    """One line added to config.py: Config has it, --set and scenario files set it,
    its range is checked, the table lists it."""
    with open(os.path.join(ROOT, "config.py"), encoding="utf-8") as fh:
        text = fh.read()
    marker = "def __getattr__"
    text = text.replace(marker, 'NEW_KNOB: "m > 0 | a knob a user added" = 2.0\n\n\n' + marker)
    (tmp_path / "config.py").write_text(text, encoding="utf-8")
    (tmp_path / "s.toml").write_text("new_knob = 4.5\n", encoding="utf-8")
    script = (
        "import config, parameters\n"
        "print(config.load_config().new_knob)\n"
        "print(config.load_config(sets=['new_knob=3']).new_knob)\n"
        "print(config.load_config('s.toml').new_knob)\n"
        "try:\n"
        "    config.load_config(sets=['new_knob=-1'])\n"
        "except config.ConfigError as exc:\n"
        "    print(exc)\n"
        "print([row for row in parameters.markdown_table().splitlines() if 'NEW_KNOB' in row][0])\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), ROOT]))
    out = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env,
                         capture_output=True, text=True, check=True).stdout.splitlines()
    assert out == ["2.0", "3.0", "4.5", "--set new_knob: new_knob: must be > 0, got -1.0",
                   "| `NEW_KNOB` | 2.0 | m > 0 | a knob a user added |"]
