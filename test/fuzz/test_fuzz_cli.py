"""Fuzzing the command line (`kmdkl_racing.cli.main`): random and garbage arguments to every command, and
every input file of the commands that read one replaced by a bad one (missing, empty, garbage bytes, a
YAML or JSON document of the wrong shape, a directory of garbage). Every error ends the command with a
non-zero exit code and one line `kmdkl-racing COMMAND: error: ...` (argparse's usage error for bad
arguments); no traceback, ever."""
import importlib
import json
import shutil
import tempfile
from pathlib import Path
from unittest import mock

import pytest
from hypothesis import HealthCheck, example, given
from hypothesis import strategies as st

from fuzzing import examples, yaml_values
from kmdkl_racing import cli

SCRATCH = Path(tempfile.mkdtemp(prefix="kmdkl_fuzz_cli_"))
HELP_OR_VERSION = ("-h", "--help", "--version")


class Ran(Exception):
    """The arguments parsed: the command would run (the parser fuzz stops it there)."""


def exit_code(argv):
    """main(argv)'s exit status: its return value, or SystemExit's code."""
    try:
        return cli.main(argv)
    except SystemExit as stop:
        return stop.code if isinstance(stop.code, int) else 1


def asks_for_help(argv) -> bool:
    """Whether argv holds -h, --help or --version, or an abbreviation argparse takes for one."""
    return any(token in HELP_OR_VERSION or (len(token) > 2 and any(flag.startswith(token) for flag in
                                                                   HELP_OR_VERSION[1:]))
               for token in argv)


def assert_one_clear_line(captured, command=None):
    """No traceback; the last line of stderr is the error, one line naming the command. Without a command:
    argparse's usage error, which quotes the arguments it refuses as they are (newlines included)."""
    text = captured.out + captured.err
    assert "Traceback" not in text, text
    if command is None:
        assert "kmdkl-racing" in captured.err and "error:" in captured.err, captured.err
        return
    last = captured.err.rstrip("\n").split("\n")[-1]  # split("\n"): an argument may hold \x1e, a line end to splitlines
    assert "error:" in last, captured.err
    assert last.startswith("kmdkl-racing %s: error: " % command), last


# ---------------------------------------------------------------------- arguments
def flags_of(command):
    parser = cli.build_parser([command])
    sub = next(action for action in parser._actions if action.dest == "command").choices[command]
    return sorted(flag for action in sub._actions for flag in action.option_strings if flag not in ("-h", "--help"))


@st.composite
def arguments(draw):
    """A command (or garbage) and tokens: its own flags, unknown ones, numbers, words and paths."""
    command = draw(st.one_of(st.sampled_from(sorted(cli.COMMANDS)), st.sampled_from(sorted(cli.COMMANDS)),
                             st.text(max_size=8)))
    flags = flags_of(command) if command in cli.COMMANDS else []
    token = st.one_of(st.sampled_from(flags) if flags else st.nothing(), st.sampled_from(["--nope", "-x", "--", "-"]),
                      st.integers(-10 ** 12, 10 ** 12).map(str), st.sampled_from(["nan", "inf", "-1", "0", "1e999"]),
                      st.text(max_size=10), st.sampled_from(["/nonexistent/file.yaml", str(SCRATCH), ""]))
    return [command] + draw(st.lists(token, max_size=6))


@examples(70, slow=True, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(argv=arguments())
@example(argv=["race", "--laps", "x"])
@example(argv=["make-models", "\n0"])  # argparse quotes the refused argument, its newline too
def test_bad_arguments_are_a_usage_error_never_a_traceback(capsys, argv):
    """Every command's parser (the command's run() replaced: the arguments are all that is fuzzed here)."""
    capsys.readouterr()
    patches = [mock.patch.object(importlib.import_module(module), "run", side_effect=Ran)
               for module, _ in cli.COMMANDS.values()]
    for patch in patches:
        patch.start()
    try:
        code = exit_code(argv)
    except Ran:
        return
    finally:
        for patch in patches:
            patch.stop()
    captured = capsys.readouterr()
    if code == 0:
        assert asks_for_help(argv), argv
        return
    assert code == 2, (argv, code)
    assert_one_clear_line(captured)


# ---------------------------------------------------------------------- bad input files
def bad_path(kind: str, content) -> str:
    """A bad input of `kind`, made fresh in SCRATCH."""
    root = Path(tempfile.mkdtemp(dir=SCRATCH))
    path = root / "input"
    if kind == "missing":
        return str(root / "does-not-exist")
    if kind == "directory":
        path.mkdir()
    elif kind == "garbage directory":  # what a model or dataset directory holds, in garbage
        path.mkdir()
        for name in ("model.json", "model.pt", "dataset.json", "results.json", "race_000.npz"):
            (path / name).write_bytes(content if isinstance(content, bytes) else json.dumps(content).encode())
    elif kind == "json":
        path.write_text(json.dumps(content))
    elif kind == "yaml":
        import yaml

        path.write_text(yaml.safe_dump(content))
    else:
        path.write_bytes(content if isinstance(content, bytes) else b"")
    return str(path)


json_scalars = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(-5, 5), st.text(max_size=5))
json_values = st.recursive(json_scalars,
                           lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                   st.dictionaries(st.text(max_size=8), inner, max_size=3)),
                           max_leaves=8)
bad_inputs = st.one_of(st.tuples(st.sampled_from(["missing", "directory", "empty"]), st.none()),
                       st.tuples(st.just("garbage"), st.binary(max_size=100)),
                       st.tuples(st.just("garbage directory"), st.one_of(st.binary(max_size=50), json_values)),
                       st.tuples(st.just("json"), json_values), st.tuples(st.just("yaml"), yaml_values(6)))

# command lines whose every input file is BAD (formatted with one bad path each) and whose output is OUT;
# each command reads the bad file before it does any work
BAD_COMMANDS = [
    ["calibrate", "--model-dir", "{bad}", "--data", "{bad}"],
    ["extract-bag", "{bad}", "--out", "{out}"],
    ["extract-bag", "{bad}", "--out", "{out}", "--reader", "rosbags"],
    ["replay-estimator", "{bad}"],
    ["race", "--out", "{out}", "--track", "{bad}"],
    ["race", "--out", "{out}", "--config", "{bad}"],
    ["race", "--out", "{out}", "--policy", "{bad}"],
    ["evaluate", "--out", "{out}", "--config", "{bad}"],
    ["generate", "--policy", "aggressive", "--out", "{out}", "--config", "{bad}"],
    ["generate", "--policy", "{bad}", "--out", "{out}"],
    ["results-section", "--results", "{bad}", "--print"],
    ["train", "--model", "dnn", "--data", "{bad}", "--out", "{out}"],
    ["train", "--model", "kmdkl", "--data", "{bad}", "--out", "{out}"],
]


@examples(120, slow=True, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(template=st.sampled_from(BAD_COMMANDS), bad=bad_inputs)
# an empty file without the .bag suffix: rosbags' AnyReaderError escaped (its reader was made outside the guard)
@example(template=["extract-bag", "{bad}", "--out", "{out}", "--reader", "rosbags"], bad=("empty", None))
# a dataset.json holding null (or a list): AttributeError in read_metadata
@example(template=["train", "--model", "dnn", "--data", "{bad}", "--out", "{out}"], bad=("garbage directory", None))
@example(template=["train", "--model", "dnn", "--data", "{bad}", "--out", "{out}"],
         bad=("garbage directory", {"format": 1, "races": [3]}))
# a NUL in a YAML file: the parser's error spans two lines, and so did the CLI's
@example(template=["race", "--out", "{out}", "--track", "{bad}"], bad=("garbage", b"\x00"))
# a results.json holding null: a TypeError in results-section
@example(template=["results-section", "--results", "{bad}", "--print"], bad=("json", None))
def test_a_bad_input_file_ends_the_command_with_one_clear_line(capsys, template, bad):
    capsys.readouterr()
    path = bad_path(*bad)
    out = tempfile.mkdtemp(dir=SCRATCH)
    argv = [part.format(bad=path, out=out) for part in template]
    try:
        code = exit_code(argv)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    captured = capsys.readouterr()
    assert code != 0, "%s with %s input %s exited 0:\n%s" % (template[0], bad[0], path, captured.out)
    assert_one_clear_line(captured, template[0])


def test_a_multi_line_error_is_printed_as_one_line(capsys, tmp_path):
    """A YAML error's message spans lines ('while parsing ... in "<file>", line 1'): the CLI's error was
    three lines; it is one."""
    track = tmp_path / "track.yaml"
    track.write_text("segments: [1, 2\nwidth: 1\n")
    assert exit_code(["race", "--out", str(tmp_path / "out"), "--track", str(track)]) == 2
    captured = capsys.readouterr()
    assert len(captured.err.strip().split("\n")) == 1, captured.err
    assert captured.err.startswith("kmdkl-racing race: error: track file %s is not valid YAML" % track)


@pytest.mark.parametrize("argv", [[], ["--nope"], ["race", "--laps"], ["train"], ["no-such-command"]])
def test_the_usage_errors_are_argparse_s(capsys, argv):
    assert exit_code(argv) == 2
    assert_one_clear_line(capsys.readouterr())
