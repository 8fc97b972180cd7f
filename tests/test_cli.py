"""The CLI: one convention for every command (one-line errors, --quiet, Path arguments, stdout for results and
stderr for the rest), coordinates with a leading minus sign, progress that suits a terminal and a log file."""

from __future__ import annotations

import argparse
import ast
import logging
import re
from pathlib import Path

import pytest

from tridentnet.cli import build_parser, main
from tridentnet.cli_args import join_negative_coordinates


def test_negative_coordinates_are_read_as_values():
    argv = ["route", "--start", "-33.86,151.2,90", "--goal", "-33.87,151.21", "--osm", "-x.osm"]
    assert join_negative_coordinates(argv) == [
        "route",
        "--start=-33.86,151.2,90",
        "--goal=-33.87,151.21",
        "--osm",
        "-x.osm",
    ]


def test_southern_origin_world(tmp_path, capsys):
    assert main(["world", "synth", "--out", str(tmp_path / "w"), "--origin", "-33.86,151.2"]) == 0
    assert '"origin_lat_deg": -33.86' in (tmp_path / "w" / "manifest.json").read_text()


def test_os_errors_are_one_line(tmp_path, capsys):
    from tridentnet.globalplan.sample import tiny_town_osm_path

    rc = main(
        [
            "route",
            "--osm",
            str(tiny_town_osm_path()),
            "--start",
            "32.8801,-117.2335,90",
            "--goal",
            "32.8815,-117.2329",
            "--json",
            str(tmp_path),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "is a folder" in err[0] and "Traceback" not in err[0]


# ------------------------------------------------------------------------------------- one convention
COMMANDS = {
    "osm-info",
    "route",
    "world",
    "dataset",
    "train",
    "evaluate",
    "visualize",
    "map",
    "drive",
    "export",
    "plan-bag",
    "demo",
    "benchmark",
}
#: Arguments that name a file or folder: each must be parsed as a pathlib.Path.
PATH_DESTS = {"file", "osm", "out", "world", "data", "run", "dataset", "source", "path", "paths", "predictions", "png"}


def _leaf_parsers(parser: argparse.ArgumentParser, prog: str = "tridentnet"):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prog, parser
        return
    for name, child in subs[0].choices.items():
        yield from _leaf_parsers(child, f"{prog} {name}")


def test_every_command_takes_quiet_and_paths():
    parser = build_parser()
    leaves = dict(_leaf_parsers(parser))
    assert {p.split()[1] for p in leaves} == COMMANDS
    assert len(leaves) >= 20  # every subcommand of today, e.g. world import av2|lanelet2|commonroad|...
    for prog, p in leaves.items():
        options = {s for a in p._actions for s in a.option_strings}
        assert "--quiet" in options, prog
        for a in p._actions:
            is_source_spec = ":" in str(a.metavar)  # DIR[:train|:test]: a folder with an optional split suffix
            if a.dest in PATH_DESTS and not isinstance(a, argparse._StoreTrueAction) and not is_source_spec:
                assert a.type is Path, f"{prog} {a.dest}"


@pytest.mark.parametrize(
    ("argv", "pattern"),
    [
        (["world", "synth", "--out", "X", "--seed", "x"], "argument --seed: expected a non-negative integer"),
        (["dataset", "build", "--world", "W"], "the following arguments are required: --out"),
        (["evaluate", "--run", "R", "--data", "D", "--batch-size", "x"], "argument --batch-size: invalid int value"),
        (["visualize", "--run", "R", "--data", "D", "--out", "X", "--n", "-2"], "argument --n: must be at least 1"),
        (["route", "--osm", "F", "--start", "1,2", "--goal", "1,nan"], "argument --goal: '1,nan': values must be"),
        (["world", "import", "lanelet2", "F", "--out", "X", "--drives", "0"], "argument --drives"),
        (["dataset", "build", "--world", "W", "--out", "X", "--spacing", "inf"], "must be a finite number"),
        (["train", "--data", "D", "--out", "X", "--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_usage_errors_are_one_line(argv, pattern, tmp_path, capsys):
    argv = [str(tmp_path / a) if a in ("X", "W", "R", "D", "F") else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tridentnet: error: "), err
    assert pattern in err and "usage:" not in err, err
    assert not (tmp_path / "X").exists()


def test_results_on_stdout_wrote_lines_on_stderr_and_quiet(tmp_path, capsys):
    from tridentnet.globalplan.sample import tiny_town_osm_path

    argv = ["route", "--osm", str(tiny_town_osm_path()), "--start", "32.8801,-117.2335,90"]
    argv += ["--goal", "32.8815,-117.2329", "--json", str(tmp_path / "r.json"), "--png", str(tmp_path / "p.png")]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert out.strip().endswith(" m") and out.count("\n") == 1  # the result: the route's length
    assert err.splitlines() == [f"wrote route: {tmp_path / 'r.json'}", f"wrote global plan: {tmp_path / 'p.png'}"]
    assert main([*argv, "--quiet"]) == 0
    out_q, err_q = capsys.readouterr()
    assert out_q == out and err_q == ""


def test_library_errors_do_not_name_cli_flags():
    offenders = [f"{p}:{line}: {text!r}" for p, line, text in _library_strings() if FLAG.search(text)]
    assert offenders == []


def test_library_code_reports_through_logging_only():
    offenders = []
    for path, tree in _library_trees():
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call):
                continue
            func = ast.unparse(node.func)
            to_stderr = any(k.arg == "file" and "stderr" in ast.unparse(k.value) for k in node.keywords)
            if (func == "print" and to_stderr) or func == "warnings.warn":
                offenders.append(f"{path}:{node.lineno}: {func}")
    assert offenders == []


# ------------------------------------------------------------------------------------- progress
def test_progress_off_a_terminal_is_one_line_per_stage(capsys):
    from tridentnet import progress as pg
    from tridentnet.cli import configure_logging

    handler = configure_logging()
    try:
        assert sum(pg.progress(range(1000), desc="count", unit="item")) == 499500
        with pg.progress(total=10, desc="build", unit="sample", initial=4) as bar:
            bar.update(6)
            bar.set_postfix_str("semantic map")
        with pg.progress(total=3, desc="epoch 1/2", summary=False) as bar:
            bar.update(3)
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 2 and "\r" not in "".join(err)
        assert re.fullmatch(r"count: 1000/1000 item in \d+\.\d s", err[0]), err[0]
        assert re.fullmatch(r"build: 10/10 sample \(4 done before\) in \d+\.\d s \[semantic map\]", err[1]), err[1]
        pg.silence(True)
        with pg.progress(total=3, desc="quiet") as bar:
            bar.update(3)
        assert capsys.readouterr().err == ""
    finally:
        pg.silence(False)
        logging.getLogger("tridentnet").removeHandler(handler)


def test_every_progress_bar_goes_through_tridentnet_progress():
    root = Path(__file__).resolve().parents[1] / "src" / "tridentnet"
    users = set()
    for p in sorted(root.rglob("*.py")):  # command modules included
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "tqdm" for a in node.names):
                users.add(str(p.relative_to(root)))
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "tqdm":
                users.add(str(p.relative_to(root)))
    assert users == {"progress.py"}


def test_progress_on_a_terminal_is_a_tqdm_bar(monkeypatch):
    from tqdm import tqdm

    from tridentnet import progress as pg

    monkeypatch.setattr(pg, "stderr_is_terminal", lambda: True)
    bar = pg.progress(total=5, desc="x")
    assert isinstance(bar, tqdm)
    bar.close()
    assert not isinstance(pg.progress(total=5, desc="x", disable=True), tqdm)


# ------------------------------------------------------------------------------------- helpers
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z_-]*")
CLI_FILES = {"cli.py", "cli_args.py", "demo.py", "benchmark_real.py"}  # the command modules may name their own flags


def _library_trees():
    root = Path(__file__).resolve().parents[1] / "src" / "tridentnet"
    for p in sorted(root.rglob("*.py")):
        if p.name not in CLI_FILES:
            yield p.relative_to(root), ast.parse(p.read_text(encoding="utf-8"))


def _library_strings():
    """(file, line, text) of every string literal outside docstrings in the library modules."""
    for path, tree in _library_trees():
        docs = set()
        for node in ast.walk(tree):
            body = getattr(node, "body", None)
            if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and body:
                first = body[0]
                if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                    docs.add(id(first.value))
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
                yield path, node.lineno, node.value


def test_a_nested_call_leaves_the_callers_logging(tmp_path, monkeypatch, capsys):
    """``benchmark real`` runs other commands in-process: its own log lines after them must still show."""
    import logging

    from tridentnet import benchmark_real
    from tridentnet.cli import main

    log = logging.getLogger("tridentnet.benchmark_real")

    def fake_benchmark(*args, **kwargs):
        log.info("before the nested command")
        assert main(["dataset", "info", str(tmp_path / "missing"), "--quiet"]) == 2
        log.info("after the nested command")

    monkeypatch.setattr(benchmark_real, "run_benchmark", fake_benchmark)
    assert main(["benchmark", "real", "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "before the nested command" in err and "after the nested command" in err
    assert logging.getLogger("tridentnet").handlers == [] or all(
        not getattr(h, "_tridentnet_cli", False) for h in logging.getLogger("tridentnet").handlers
    )
