"""Options declared once (issue 22): every option of run, serve, train, extract and benchmark
is a dataclass field, and a field made with ``option`` becomes an option with its help and
default, read back into the dataclass."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import pytest
import typer
import typer.main

from sayhi._option import option
from sayhi.cli import app
from sayhi.cli._options import Parsed, option_fields, with_options
from sayhi.errors import ConfigError

COMMANDS = ("run", "serve", "train", "extract", "benchmark")


def _command(name: str):
    return typer.main.get_command(app).commands[name]


def _options(cmd) -> dict:
    return {p.name: p for p in cmd.params if p.param_type_name == "option" and p.name != "help"}


def _field_default(o):
    value = o.field_default()
    if o.spec.get("many"):
        return None
    return value // o.spec["scale"] if o.spec.get("scale", 1) != 1 else value


@pytest.mark.parametrize("name", COMMANDS)
def test_every_option_of_the_command_is_a_field_with_its_help_and_default(name):
    cmd = _command(name)
    fields = {o.param: o for o in cmd.callback.option_fields}
    options = _options(cmd)
    assert options and set(options) == set(fields)  # each option a field, each field an option
    for param, opt in options.items():
        o = fields[param]
        assert opt.help == o.help() and o.help(), param
        assert opt.required == (o.field_default() is ...), param
        assert opt.required or opt.default == _field_default(o), param


@dataclass(frozen=True)
class Knobs:
    """A dataclass like the library's: two option fields, one that is not."""

    speed_s: float = option(1.5, "Seconds a thing takes.", flag="--speed")
    size_kib: int = option(2048, "Largest thing, in KiB.", flag="--size-kib", scale=1024, min=1)
    names: tuple[str, ...] = option((), "A name (repeatable).", flag="--name", many=True)
    internal: int = 7


def _app_with(*classes, env_prefix=None):
    got = {}
    demo = typer.Typer()

    @demo.command()
    @with_options(*classes, env_prefix=env_prefix)
    def go(args: Parsed, where: str = typer.Argument("here")) -> None:
        got.update(where=where, **{c.__name__: args.build(c) for c in classes})

    @demo.command()
    def other() -> None:  # a second command: typer then keeps `go` as a subcommand
        pass

    return demo, got


def test_a_field_added_to_a_dataclass_appears_with_its_help_and_default_and_is_read_back():
    from typer.testing import CliRunner

    Extended = dataclasses.make_dataclass(
        "Extended", [("retries", int, option(3, "How often to try again."))], bases=(Knobs,),
        frozen=True)  # fmt: skip
    demo, got = _app_with(Extended)
    runner = CliRunner()
    shown = runner.invoke(demo, ["go", "--help"], env={"COLUMNS": "200", "NO_COLOR": "1"})
    assert shown.exit_code == 0, shown.output
    for text in ("--retries", "How often to try again.", "[default: 3]", "--speed",
                 "[default: 1.5]", "--size-kib", "[default: 2]", "--name"):  # fmt: skip
        assert text in shown.output, text
    assert "--internal" not in shown.output  # a plain field is no option
    done = runner.invoke(demo, ["go", "there", "--retries", "5", "--size-kib", "4",
                                "--name", "a", "--name", "b"])  # fmt: skip
    assert done.exit_code == 0, done.output
    assert got == {"where": "there", "Extended": Extended(speed_s=1.5, size_kib=4096,
                                                          names=("a", "b"), retries=5)}  # fmt: skip
    assert runner.invoke(demo, ["go"]).exit_code == 0
    assert got["Extended"] == Extended()  # nothing given: the dataclass's defaults


def test_options_read_the_environment_and_a_flag_given_wins(monkeypatch):
    from typer.testing import CliRunner

    demo, got = _app_with(Knobs, env_prefix="DEMO_")
    runner = CliRunner()
    assert runner.invoke(demo, ["go"], env={"DEMO_SPEED": "4.5"}).exit_code == 0
    assert got["Knobs"].speed_s == 4.5
    assert runner.invoke(demo, ["go", "--speed", "2"], env={"DEMO_SPEED": "4.5"}).exit_code == 0
    assert got["Knobs"].speed_s == 2.0
    assert runner.invoke(demo, ["go"]).exit_code == 0
    assert got["Knobs"].speed_s == 1.5


def test_one_flag_for_two_fields_is_refused_at_import():
    @dataclass(frozen=True)
    class Other:
        speed: float = option(2.0, "Another speed.")

    option_fields(Other)  # alone it is fine
    with pytest.raises(TypeError, match="--speed of Other.speed is also Knobs.speed_s's"):
        option_fields(Knobs, Other)


def _serve_args(argv: list[str], env: dict | None = None) -> Parsed:
    cmd = _command("serve")
    ctx = cmd.make_context("serve", argv, default_map=None, auto_envvar_prefix=None)
    return Parsed(cmd.callback.option_fields, ctx.params)


def test_serve_reads_sayhi_variables_and_a_flag_wins(monkeypatch):
    from sayhi.cli._serve import ServeOptions
    from sayhi.server import OllamaOptions, ServerConfig

    for name, value in {"SAYHI_PORT": "8123", "SAYHI_HOST": "0.0.0.0",
                        "SAYHI_DATABASE_URL": "sqlite:///x.db", "SAYHI_MEDIA_DIR": "/srv/media",
                        "SAYHI_MEDIA_MAX_MIB": "2", "SAYHI_LLM_TIMEOUT": "3.5"}.items():  # fmt: skip
        monkeypatch.setenv(name, value)
    args = _serve_args([])
    o = args.build(ServeOptions)
    assert (o.port, o.host, o.database_url) == (8123, "0.0.0.0", "sqlite:///x.db")
    config = args.build(ServerConfig, database_url=o.database_url, robot_key="r" * 16,
                        admin_key="a" * 16, llm=args.build(OllamaOptions))  # fmt: skip
    assert config.media_dir == Path("/srv/media") and config.media_folder() == Path("/srv/media")
    assert config.media_max_bytes == 2 * 1024 * 1024
    assert config.llm.timeout_s == 3.5
    flags = _serve_args(["--port", "9000", "--media-max-mib", "7", "--media-dir", "m"])
    assert flags.build(ServeOptions).port == 9000
    assert flags.get(ServerConfig, "media_max_bytes") == 7 * 1024 * 1024
    assert flags.get(ServerConfig, "media_dir") == Path("m")


def test_serve_without_environment_keeps_the_library_defaults(monkeypatch):
    from sayhi.server import ServerConfig

    for name in ("SAYHI_MEDIA_DIR", "SAYHI_MEDIA_MAX_MIB", "SAYHI_MAX_BODY_KIB"):
        monkeypatch.delenv(name, raising=False)
    args = _serve_args([])
    assert args.get(ServerConfig, "media_max_bytes") == ServerConfig.default("media_max_bytes")
    assert args.get(ServerConfig, "max_body_bytes") == ServerConfig.default("max_body_bytes")
    assert args.get(ServerConfig, "media_dir") is None


def test_serve_key_files_are_read_and_a_key_given_wins(tmp_path):
    from sayhi.cli._serve import ServeOptions, _keys

    (tmp_path / "admin").write_text("admin-key-from-a-secret-file\nignored\n")
    (tmp_path / "robot").write_text("robot-key-from-a-file-000\n")
    keys = _keys(ServeOptions(admin_key_file=tmp_path / "admin", robot_key="robot-key-given-00000",
                              robot_key_file=tmp_path / "robot"), tmp_path / "data")  # fmt: skip
    assert keys == {"robot_key": "robot-key-given-00000",
                    "admin_key": "admin-key-from-a-secret-file", "viewer_key": None}  # fmt: skip
    assert not (tmp_path / "data" / "keys.json").exists()  # nothing generated: both were given
    keys = _keys(ServeOptions(admin_key_file=tmp_path / "admin"), tmp_path / "data")
    assert keys["admin_key"] == "admin-key-from-a-secret-file"
    assert keys["robot_key"] and keys["viewer_key"]  # from keys.json, generated
    (tmp_path / "empty").write_text("\n")
    for path, what in ((tmp_path / "empty", "is empty"), (tmp_path / "missing", "cannot be read")):
        with pytest.raises(ConfigError, match=what) as err:
            _keys(ServeOptions(admin_key_file=path), tmp_path / "data")
        assert "--admin-key-file" in str(err.value) and "\n" not in str(err.value)


def test_run_builds_its_options_objects_from_the_fields():
    from sayhi.runtime import LaunchOptions, StationOptions, ViewOptions

    cmd = _command("run")
    argv = ["--model", "m", "--replay", "d", "--interaction", "a", "--interaction", "b",
            "--station", "s-9", "--lost-after", "4.5", "--view-port", "0", "--realtime"]  # fmt: skip
    args = Parsed(cmd.callback.option_fields, cmd.make_context("run", argv).params)
    station = args.build(StationOptions, consent="always")
    assert (station.station_id, station.lost_after_s, station.consent) == ("s-9", 4.5, "always")
    opts = args.build(LaunchOptions, station=station)
    assert opts.interactions == ("a", "b") and opts.replay == Path("d") and opts.realtime
    assert opts.camera is None and opts.video is None and opts.station is station
    assert args.build(ViewOptions).port == 0
