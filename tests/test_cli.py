"""Tests of the ``adoc-cvx`` command line, in-process through ``cli.main`` (one subprocess
test of the installed console script)."""

from __future__ import annotations

import json
import logging
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import yaml
from _scenarios import diag_cov, free_scenario, interrupt_at_call

from adoc_cvx import __version__, api, cli
from adoc_cvx import bench as benchmarking_module
from adoc_cvx.config import PLANNER_METHODS, config_to_dict, dump_config, load_config
from adoc_cvx.methods import method_names


def _cov(v: float) -> list:
    return diag_cov(v)


def scenario(**top: object) -> dict:
    return free_scenario("cli-test", **top)


def _write(path: Path, data: dict) -> str:
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.fixture
def config_file(tmp_path) -> str:
    return _write(tmp_path / "scenario.yaml", scenario())


def _main(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _assert_clean_error(err: str, *fragments: str) -> None:
    assert err.startswith("adoc-cvx: "), err
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


# --- version, help ------------------------------------------------------------------------


def test_console_script_prints_the_version() -> None:
    script = shutil.which("adoc-cvx", path=str(Path(sys.executable).parent))
    if script is None:
        pytest.skip("the adoc-cvx console script is not installed next to this interpreter")
    done = subprocess.run([script, "--version"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == f"adoc-cvx {__version__}"


def test_python_dash_m_runs_the_cli_with_its_exit_codes(tmp_path: Path) -> None:
    ok = subprocess.run(
        [sys.executable, "-m", "adoc_cvx.cli", "--version"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert ok.returncode == 0 and ok.stdout.strip() == f"adoc-cvx {__version__}"
    failed = subprocess.run(
        [
            sys.executable,
            "-m",
            "adoc_cvx.cli",
            "run",
            "paper",
            "--set",
            "robots.count=-3",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert failed.returncode != 0 and "robots.count" in failed.stderr


def test_a_run_without_figures_loads_no_plotting_or_table_library(tmp_path: Path) -> None:
    # matplotlib only when figures are written; pandas, pyarrow and dask never in a run
    code = (
        "import sys\n"
        "from adoc_cvx.cli import main\n"
        f"main(['run', 'small', '--out', {str(tmp_path / 'run')!r}, '-q', '--set',"
        " 'output.figures=false', '--set', 'time.max_steps=2'])\n"
        "heavy = ('matplotlib', 'pandas', 'pyarrow', 'dask', 'distributed', 'PIL')\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & set(heavy)))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert (tmp_path / "run" / "metrics.json").exists(), done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]", done.stdout


@pytest.mark.parametrize("configured_by", ["set", "file"])
def test_run_collects_no_garbage_before_the_run_and_leaves_the_collector_on(
    tmp_path: Path, configured_by: str
) -> None:
    """``adoc-cvx run`` imports the package and reads its configuration without a garbage
    collection (without the switch, the imports make a few hundred), then freezes what is
    alive and turns the collector back on for the run. ``--set`` loads the configuration's
    modules while the arguments are parsed, a configuration file in the command."""
    arguments = ["run", "--out", str(tmp_path / "run"), "-q"]
    if configured_by == "set":
        arguments += ["small", "--set", "output.figures=false", "--set", "time.max_steps=2"]
    else:
        data = config_to_dict(load_config("small"))
        data["output"]["figures"], data["time"]["max_steps"] = False, 2
        (tmp_path / "small.yaml").write_text(dump_config(load_config(data)))
        arguments.append(str(tmp_path / "small.yaml"))
    code = (
        "import gc, sys\n"
        "import adoc_cvx.cli._commands as commands\n"  # light: the package's heavy part is not
        "assert 'adoc_cvx.api' not in sys.modules and 'cvxpy' not in sys.modules\n"
        "collections = []\n"
        "gc.callbacks.append(lambda phase, info: phase == 'stop' and collections.append(1))\n"
        "seen = {}\n"
        "original = commands._check_out_dir\n"  # called right after the configuration is read
        "def check_out_dir(path):\n"
        "    seen.update(n=len(collections), on=gc.isenabled(), frozen=gc.get_freeze_count())\n"
        "    return original(path)\n"
        "commands._check_out_dir = check_out_dir\n"
        "gc.collect()\n"
        "collections.clear()\n"
        "from adoc_cvx.cli import main\n"
        f"main({arguments!r})\n"
        "print(seen['n'], seen['on'], seen['frozen'] > 100000, gc.isenabled(),"
        " 'cvxpy' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "0 True True True True", done.stdout


def test_help_loads_neither_cvxpy_nor_pot() -> None:
    """``adoc-cvx run --help`` (and ``import adoc_cvx``) imports no solver library: the
    modules of :mod:`adoc_cvx.ot` that need CVXPY or POT load on first use of a name, and POT
    itself only with the first exact transport (``adoc-cvx scenarios`` does not import it)."""
    code = (
        "import contextlib, io, sys\n"
        "import adoc_cvx\n"
        "from adoc_cvx.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
        "    code = main(['run', '--help'])\n"
        "assert code == 0 and 'config' in out.getvalue()\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'cvxpy', 'ot', 'networkx'}))\n"
        "import adoc_cvx.ot as aot\n"
        "from adoc_cvx.ot.wg_metric import wg_distance\n"
        "assert aot.wg_distance is wg_distance and 'cvxpy' in sys.modules\n"
        "print('wg_distance' in dir(aot), hasattr(aot, 'no_such_name'))\n"
        "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
        "    code = main(['scenarios'])\n"  # loads every built-in configuration
        "assert code == 0 and 'paper' in out.getvalue()\n"
        "print('ot' in sys.modules)\n"  # POT is imported by the first exact transport
        "aot.exact_transport_plan([0.5, 0.5], [1.0], [[1.0], [2.0]])\n"
        "print('ot' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["[]", "True False", "False", "True"]


def test_version_and_help_in_process(capsys) -> None:
    code, out, _ = _main(capsys, "--version")
    assert code == 0 and out.strip() == f"adoc-cvx {__version__}"
    code, out, _ = _main(capsys, "--help")
    assert code == 0
    for command in ("run", "compare", "scenarios", "bench"):
        assert f"    {command}" in out, command
    code, out, _ = _main(capsys, "run", "--help")
    assert code == 0
    for option in ("--method", "--solver", "--robots", "--seed", "--out", "--quiet", "--verbose"):
        assert option in out, option


def test_no_command_prints_help_and_exits_2(capsys) -> None:
    code, out, err = _main(capsys)
    assert code == 2 and out == "" and "usage: adoc-cvx" in err


def test_cli_methods_are_the_registered_ones() -> None:
    assert list(cli.METHODS) == method_names() == list(PLANNER_METHODS)


# --- bad input: exit 2, one message, no traceback -------------------------------------------


def _bad_inputs(tmp: Path) -> list[tuple[list[str], tuple[str, ...]]]:
    good = _write(tmp / "good.yaml", scenario())
    broken = tmp / "broken.yaml"
    broken.write_text("region: {width: 6.0, height: 4.0\nrobots: [\n")
    unknown = _write(tmp / "unknown.yaml", scenario(robotz={"count": 3}))
    a_file = tmp / "a_file"
    a_file.write_text("")
    return [
        (["frobnicate"], ("invalid choice",)),
        (["run"], ("the following arguments are required: config",)),
        (["run", "no_such_scenario"], ("not a built-in scenario", "small")),
        (["run", str(tmp / "missing.yaml")], ("does not exist",)),
        (["run", str(broken)], ("YAML syntax error at line",)),
        (["run", unknown], ("robotz", "unknown key", "did you mean 'robots'")),
        (["run", good, "--method", "magic"], ("argument --method", "invalid choice")),
        (["run", good, "--solver", "NO_SUCH_SOLVER"], ("argument --solver", "CLARABEL")),
        (["run", good, "--robots", "0"], ("argument --robots", "positive integer", "0")),
        (["run", good, "--robots", "many"], ("argument --robots", "'many'")),
        (["run", good, "--seed", "-1"], ("argument --seed", "non-negative")),
        (["run", good, "--out", str(a_file)], ("exists and is not a directory",)),
        (["run", good, "--out", str(a_file / "sub")], ("is a file",)),
        (["run", good, "-q", "-v"], ("--quiet and --verbose",)),
        (["compare", good, "--methods", "adoc", "adoc"], ("adoc given more than once",)),
        (["compare", good, "--methods", "bogus"], ("argument --methods", "invalid choice")),
        (["bench"], ("missing NAME",)),
        (["bench", "solvers", "--repeats", "0"], ("argument --repeats",)),
    ]


def test_every_bad_input_gives_one_clean_message_and_exit_2(tmp_path, capsys) -> None:
    for argv, fragments in _bad_inputs(tmp_path):
        code, out, err = _main(capsys, *argv)
        assert code == 2, (argv, err)
        assert out == "", argv
        _assert_clean_error(err, *fragments)
        if not err.startswith("adoc-cvx: configuration error:"):
            assert err.count("\n") == 1, (argv, err)  # exactly one line
    assert not (tmp_path / "runs").exists()  # nothing was run


# --- run ----------------------------------------------------------------------------------


def test_run_writes_results_and_exits_0(tmp_path, config_file, capsys) -> None:
    out_dir = tmp_path / "out"
    options = "--method sapf --robots 12 --seed 3 --no-figures".split()
    code, out, err = _main(capsys, "run", config_file, *options, "--out", str(out_dir))
    assert code == 0, err
    assert "sapf: success" in out and str(out_dir) in out
    assert "it/s" not in err and "step/s" not in err  # no bar on a non-terminal stderr
    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert metrics["method"] == "sapf" and metrics["success"] is True
    assert metrics["n_robots"] == 12
    resolved = yaml.safe_load((out_dir / "config.yaml").read_text())
    assert resolved["seed"] == 3 and resolved["robots"]["count"] == 12
    assert resolved["output"]["dir"] == str(out_dir)
    assert {p.name for p in out_dir.iterdir()} == {
        "metrics.json",
        "trajectories.npz",
        "config.yaml",
        "replans.json",
    }


def test_unreachable_goal_exits_1_with_the_reason(tmp_path, capsys) -> None:
    box = [
        {"rect": [3.6, 1.1, 5.4, 1.4]},
        {"rect": [3.6, 2.6, 5.4, 2.9]},
        {"rect": [3.6, 1.1, 3.9, 2.9]},
        {"rect": [5.1, 1.1, 5.4, 2.9]},
    ]
    path = _write(
        tmp_path / "boxed.yaml",
        scenario(
            obstacles={"truth": box, "prior": box},
            goal={"weights": [1.0], "means": [[4.5, 2.0]], "covariances": [_cov(0.05)]},
            # the first sensing sees the whole box: a prior wall never sensed is only a
            # belief the planner would go and check (tests/test_exploration.py)
            sensor={"radius": 8.0, "occlusion": False},
        ),
    )
    code, out, err = _main(capsys, "run", path, "--out", str(tmp_path / "o"), "-q")
    assert code == 1
    assert "adoc: unreachable" in out
    _assert_clean_error(err, "did not reach the goal (unreachable)", "enclosed by sensed obstacles")
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["success"] is False and metrics["status"] == "unreachable"
    assert metrics["steps"] <= 1


_interrupt_at_call = interrupt_at_call


def test_ctrl_c_writes_what_was_recorded_and_exits_130(
    tmp_path, config_file, capsys, monkeypatch
) -> None:
    _interrupt_at_call(monkeypatch, 6)
    out_dir = tmp_path / "o"
    code, out, err = _main(capsys, "run", config_file, "--out", str(out_dir), "--no-figures")
    assert code == 130
    _assert_clean_error(err, "interrupted")
    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["success"] is False
    assert metrics["steps"] == 5
    loaded = api.RunResult.load(out_dir)
    assert loaded.status == "interrupted" and loaded.positions.shape == (6, 30, 2)


def test_ctrl_c_while_saving_exits_130_without_partial_files(
    tmp_path, config_file, capsys, monkeypatch
) -> None:
    import numpy as np

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(np.lib.format, "write_array", interrupted)
    out_dir = tmp_path / "o"
    code, _, err = _main(capsys, "run", config_file, "--out", str(out_dir), "-q")
    assert code == 130 and err == "adoc-cvx: interrupted\n"
    assert not out_dir.exists() or list(out_dir.iterdir()) == []


def test_compare_writes_table_and_directories(tmp_path, config_file, capsys) -> None:
    out_dir = tmp_path / "cmp"
    options = "--methods sapf spp --robots 10 --no-figures --quiet".split()
    code, out, err = _main(capsys, "compare", config_file, *options, "--out", str(out_dir))
    assert code == 0, err
    assert err == ""
    assert "| sapf |" in out and "| spp |" in out and out.startswith("| Approach |")
    assert sorted(p.name for p in out_dir.iterdir()) == ["sapf", "spp", "table1.csv", "table1.md"]
    assert (out_dir / "table1.md").read_text() in out


def test_compare_interrupted_exits_130(tmp_path, config_file, capsys, monkeypatch) -> None:
    _interrupt_at_call(monkeypatch, 3)
    out_dir = tmp_path / "cmp"
    options = "--methods sapf spp --no-figures -q".split()
    code, _, err = _main(capsys, "compare", config_file, *options, "--out", str(out_dir))
    assert code == 130
    _assert_clean_error(err, "interrupted; results written for: sapf")
    assert json.loads((out_dir / "sapf" / "metrics.json").read_text())["status"] == "interrupted"
    assert not (out_dir / "spp").exists() and (out_dir / "table1.md").is_file()


# --- logging and unexpected errors --------------------------------------------------------


def _noisy_run_config(monkeypatch) -> None:
    original = api.run_config

    def run_config(config, **options):
        logging.getLogger("adoc_cvx.planning").warning("plan is %s\n  second line", "poor")
        logging.getLogger("adoc_cvx.planning").info("replanned at step %d", 3)
        warnings.warn("a numerical warning", RuntimeWarning, stacklevel=1)
        return original(config, **options)

    monkeypatch.setattr(api, "run_config", run_config)


def test_warnings_are_one_line_each_through_logging(
    tmp_path, config_file, capsys, monkeypatch
) -> None:
    _noisy_run_config(monkeypatch)
    logger = logging.getLogger("adoc_cvx")
    before = (list(logger.handlers), logger.level, logger.propagate, warnings.showwarning)
    argv = ["run", config_file, "--method", "sapf", "--out", str(tmp_path / "o"), "--no-figures"]
    code, _, err = _main(capsys, *argv)
    assert code == 0
    assert err.splitlines() == [
        "adoc-cvx: warning: plan is poor second line",
        "adoc-cvx: warning: RuntimeWarning: a numerical warning",
    ]
    after = (list(logger.handlers), logger.level, logger.propagate, warnings.showwarning)
    assert after == before  # main() restored the logging configuration
    # --verbose adds the informational records; --quiet drops the warnings
    code, _, err = _main(capsys, *argv, "--verbose")
    assert code == 0 and "adoc-cvx: info: replanned at step 3" in err.splitlines()
    code, _, err = _main(capsys, "-q", *argv)
    assert code == 0 and err == ""


def test_unexpected_error_is_one_line_and_verbose_shows_the_traceback(
    tmp_path, config_file, capsys, monkeypatch
) -> None:
    def broken(config, **options):
        raise RuntimeError("boom")

    monkeypatch.setattr(api, "run_config", broken)
    argv = ["run", config_file, "--out", str(tmp_path / "o")]
    code, _, err = _main(capsys, *argv)
    assert code == 1
    assert err == "adoc-cvx: error: RuntimeError: boom (run with --verbose for the traceback)\n"
    code, _, err = _main(capsys, *argv, "-v")
    assert code == 1 and "Traceback" in err and "RuntimeError: boom" in err


# --- scenarios, bench -----------------------------------------------------------------------


def test_scenarios_lists_the_builtin_scenarios(capsys) -> None:
    code, out, _ = _main(capsys, "scenarios")
    assert code == 0
    builtins = out.split("\n\n")[0]  # the families follow (tests/test_scenarios.py)
    names = [line.split()[0] for line in builtins.splitlines()]
    assert names == [
        "clutter",
        "crossing",
        "crowd",
        "door-closes",
        "enclosed-goal",
        "goals",
        "narrow",
        "paper",
        "paper-measured",
        "prior-closed",
        "prior-open",
        "serpentine",
        "shortcut-opens",
        "small",
    ]
    assert "8 x 6 km, 60 robots" in out and "20 x 16 km, 500 robots" in out


def test_bench_solvers_forwards_its_options(tmp_path, capsys, monkeypatch) -> None:
    seen = {}

    def fake(**kwargs):
        seen.update(kwargs)
        kwargs["echo"]("table line")
        return {}

    monkeypatch.setattr(benchmarking_module, "run_solver_benchmark", fake)
    path = str(tmp_path / "b.json")
    code, out, _ = _main(capsys, "bench", "solvers", "--quick", "--repeats", "2", "--json", path)
    assert code == 0 and out == "table line\n"
    assert seen["quick"] is True and seen["repeats"] == 2 and seen["json_path"] == path


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="figure workers fork on Linux")
def test_run_draws_figures_during_the_run_byte_identical_to_drawing_after(
    tmp_path, config_file, capsys, monkeypatch
) -> None:
    """``adoc-cvx run`` submits fig. 1 before the first step, the figures needing no metric
    after the last step and before the metrics, the distances figure after them; the files
    are those ``RunResult.save`` draws in one process after the run."""
    from adoc_cvx.config import load_config
    from adoc_cvx.sim import loop
    from adoc_cvx.viz import FigureWorkers

    events: list = []
    submit, set_up, metrics = FigureWorkers.submit, loop._set_up, loop._metrics

    def recording_submit(self, jobs):
        events.append(tuple(sorted(jobs)))
        return submit(self, jobs)

    def recording(name, function):
        def wrapped(*args, **kwargs):
            events.append(name)
            return function(*args, **kwargs)

        return wrapped

    monkeypatch.setattr(FigureWorkers, "submit", recording_submit)
    monkeypatch.setattr(loop, "_set_up", recording("set_up", set_up))
    monkeypatch.setattr(loop, "_metrics", recording("metrics", metrics))
    argv = ["run", config_file, "--out", str(tmp_path / "cli"), "--set", "output.figures=true"]
    code, _, _ = _main(capsys, *argv)
    assert code == 0
    assert events == [
        ("fig1_scenario.png",),
        "set_up",
        ("fig2_snapshots.png", "time_series.png", "trajectories.png"),
        "metrics",
        ("distances.png",),
    ]
    monkeypatch.undo()
    api.run_config(load_config(config_file)).save(tmp_path / "here")
    pngs = sorted(p.name for p in (tmp_path / "here").glob("*.png"))
    assert len(pngs) == 5
    for name in pngs:
        assert (tmp_path / "cli" / name).read_bytes() == (tmp_path / "here" / name).read_bytes()
