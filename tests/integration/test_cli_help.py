"""The command line explains itself: every command's --help at 80 columns keeps option names whole, shows
the defaults written into help texts, `--version` prints the version, `models list` names the bundled and
the served model and takes `--root`."""

from __future__ import annotations

import json
import re

import pytest
import typer
from typer.testing import CliRunner

import shared
from services.cli.main import build_app


@pytest.fixture(scope="module")
def app():
    return build_app()


def _commands(group, path=()):
    """(path, click command) of every command under ``group``, groups included."""
    yield path, group
    for name, cmd in getattr(group, "commands", {}).items():
        yield from _commands(cmd, (*path, name))


def _help(app, path, columns=80) -> str:
    result = CliRunner().invoke(app, [*path, "--help"], env={"COLUMNS": str(columns)}, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


def test_every_option_name_is_whole_at_80_columns(app):
    root = typer.main.get_command(app)
    seen = 0
    for path, cmd in _commands(root):
        out = _help(app, path)
        assert "…" not in out, f"depthgrasp {' '.join(path)} --help cuts a word at 80 columns:\n{out}"
        assert max(len(line) for line in out.splitlines()) <= 80, out
        for param in cmd.params:
            for name in [*param.opts, *param.secondary_opts]:
                if name.startswith("--"):
                    assert re.search(rf"(?<![\w-]){re.escape(name)}(?![\w-])", out), (
                        f"{name} is not whole in depthgrasp {' '.join(path)} --help:\n{out}")
                    seen += 1
        assert "%%" not in out, out
    assert seen > 100  # every command was looked at


def test_help_texts_never_hide_a_default_from_rich(app):
    """A literal "[default: ...]" in a help string is rich markup and vanishes unless escaped."""
    root = typer.main.get_command(app)
    for path, cmd in _commands(root):
        for param in cmd.params:
            text = getattr(param, "help", None) or ""
            assert not re.search(r"(?<!\\)\[default", text), (path, param.name, text)


@pytest.mark.parametrize("path, expected", [
    (("train",), ["[default: lite]", "[default: 10]", "[default: 128]", "[default: 0.001]",
                  "[default: DEPTHGRASP_HOME/models]", "[default: rpy]", "[default: 0.2]",
                  "[default: no-wrap-angles]", "[default: no-noise]", "[default: auto]"]),
    (("models", "list"), ["[default: DEPTHGRASP_HOME/models]"]),
    (("models", "bundle"), ["[default: training/pretrained]"]),
    (("predict",), ["[default: 1000.0]", "[default: exact]"]),
    (("generate",), ["1% dropout, 30% edge dropout", "[default: panda]"]),
])
def test_defaults_are_shown(app, path, expected):
    out = re.sub(r"\s*│\s*", " ", _help(app, path, columns=200))  # one logical line per option
    for text in expected:
        assert text in out, f"{text!r} missing from depthgrasp {' '.join(path)} --help:\n{out}"


def test_train_help_defaults_come_from_the_config():
    from services.cli.train import _default
    from training.config import TrainConfig

    assert _default("epochs") == rf" \[default: {TrainConfig.model_fields['epochs'].default}]"


def test_version_option(app):
    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0 and result.output.strip() == shared.__version__
    assert CliRunner().invoke(app, ["version"]).output.strip() == shared.__version__


def _record(root, model_id: str) -> None:
    from training.registry import ModelRecord, ModelRegistry, now_iso

    ModelRegistry(root).save_record(ModelRecord(id=model_id, arch="lite", status="complete",
                                                created=now_iso(), config={"hand": "panda"}))


def test_models_list_root_keeps_long_ids_whole(app, tmp_path):
    long_id = "lite-panda-an-unusually-long-model-identifier-0001"
    _record(tmp_path / "reg", long_id)
    result = CliRunner().invoke(app, ["models", "list", "--root", str(tmp_path / "reg"), "--no-served"],
                                env={"COLUMNS": "80"}, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert long_id in result.output and "…" not in result.output
    assert "registry" in result.output and "1 model(s)" in result.output
    listed = CliRunner().invoke(app, ["models", "list", "--root", str(tmp_path / "reg"), "--json"])
    assert [r["id"] for r in json.loads(listed.stdout)] == [long_id]


def test_models_list_names_the_bundled_and_the_served_model(app, tmp_path, monkeypatch):
    from training.predictor import PRETRAINED_DIR

    if not (PRETRAINED_DIR / "record.json").is_file():
        pytest.skip("no bundled model in training/pretrained")
    bundled = json.loads((PRETRAINED_DIR / "record.json").read_text())["id"]
    out = CliRunner().invoke(app, ["models", "list", "--root", str(tmp_path / "empty")],
                             env={"COLUMNS": "80"}, catch_exceptions=False).output
    assert f"{bundled}: regression network" in out
    # serve's default, named by the function the service calls
    from training.predictor import load_predictor

    served = load_predictor(None).model_id
    assert re.search(rf"served by default \(.*\): {re.escape(served)}\n", out), out
    monkeypatch.setenv("DEPTHGRASP_API_DEFAULT_MODEL", "heuristic")
    out = CliRunner().invoke(app, ["models", "list"], catch_exceptions=False).output
    assert "served by default (DEPTHGRASP_API_DEFAULT_MODEL=heuristic): heuristic" in out


def test_objects_list_keeps_ids_whole_at_80_columns(app, tmp_path):
    import trimesh

    trimesh.creation.box(extents=(0.05, 0.04, 0.06)).export(tmp_path / "b.stl")
    name = "a-rather-long-object-name-for-the-listing"
    added = CliRunner().invoke(app, ["objects", "add", str(tmp_path / "b.stl"), "--name", name],
                               catch_exceptions=False)
    assert added.exit_code == 0, added.output
    out = CliRunner().invoke(app, ["objects", "list", "--set", "usr-*"], env={"COLUMNS": "80"},
                             catch_exceptions=False).output
    assert f"usr-{name}" in out and "…" not in out, out
    assert max(len(line) for line in out.splitlines()) <= 80
