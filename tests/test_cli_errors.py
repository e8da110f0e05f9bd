"""Every probe of the hostile review that used to end in a traceback: one message,
exit code 1 (2 for no verb at all), JSON under --json."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from stlopt.cli import main

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = str(ROOT / "examples" / "paper-nominal.csv")
SPEC = str(ROOT / "examples" / "paper.stl")
TASK = str(ROOT / "src" / "stlopt" / "tasks" / "paper.toml")


def fails(capsys, argv, *needles):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 1, err
    assert err.startswith("stlopt: error: ") and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.mark.parametrize("at", ["nan", "inf", "-inf", "soon"])
def test_eval_at_must_be_a_finite_time(capsys, at):
    fails(capsys, ["eval", SPEC, NOMINAL, f"--at={at}"], "--at takes a finite time")


def test_outputs_into_missing_folders_or_onto_the_wrong_kind(tmp_path, capsys):
    missing = str(tmp_path / "no" / "such" / "sig.csv")
    fails(capsys, ["eval", SPEC, NOMINAL, "--at", "all", "--out", missing],
          "the folder", "does not exist")
    fails(capsys, ["eval", SPEC, NOMINAL, "--at", "all", "--out", str(tmp_path)],
          "is a folder; give a file name")
    fails(capsys, ["simulate", TASK, "--out", missing], "does not exist")
    fails(capsys, ["simulate", TASK, "--plot", str(tmp_path / "no" / "p.png")], "does not exist")
    afile = tmp_path / "afile"
    afile.write_text("x")
    fails(capsys, ["report", str(tmp_path / "r.db"), "-o", str(afile)],
          "exists and is not a folder")
    fails(capsys, ["study", str(ROOT / "examples" / "demo-study.toml"), "--db", missing],
          "does not exist")


def test_spec_files_binary_missing_or_folders(tmp_path, capsys):
    binary = tmp_path / "phi.stl"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe")
    fails(capsys, ["eval", str(binary), NOMINAL], "not a text file")
    fails(capsys, ["eval", str(tmp_path / "missing.stl"), NOMINAL],
          "no specification file", "missing.stl")
    fails(capsys, ["eval", str(tmp_path), NOMINAL], "is a folder")


def test_no_verb_prints_usage(capsys):
    assert main([]) == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: stlopt") and "eval" in err


def test_usage_errors_are_not_doubled(capsys):
    err = fails(capsys, ["evall"])
    assert "stlopt: error: stlopt" not in err and "invalid choice" in err


def test_errors_under_json_are_json(capsys):
    assert main(["eval", "F[0,1] x >", NOMINAL, "--json"]) == 1
    out = capsys.readouterr().out
    assert "expected" in json.loads(out)["error"]


def test_metric_all_without_bounds_shows_agm_as_na(capsys):
    assert main(["eval", SPEC, NOMINAL, "--metric", "all"]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("agm"))
    assert "n/a: AGM needs each channel's range: give --bounds CHANNEL=LO:HI" in row
    assert next(line for line in out.splitlines() if line.startswith("space")).split()[1]


def test_negative_seeds_are_refused_everywhere(capsys):
    for optimizer in ("random", "cma", "bo"):
        fails(capsys, ["optimize", TASK, "--optimizer", optimizer, "--seed", "-1", "--budget",
                       "2", "--no-progress"], "a seed must be an integer from 0")
    fails(capsys, ["simulate", TASK, "--seed", "-3"], "a seed must be an integer from 0")


def test_summary_into_a_closed_pipe_is_quiet(tmp_path):
    from stlopt.study.config import study_from_toml
    from stlopt.study.execute import run_study

    db = tmp_path / "r.db"
    run_study(study_from_toml('[study]\nname = "p"\nbudget = 2\nseeds = 3\nmetrics = ["space",'
                              ' "lse", "new", "avg"]\noptimizers = ["random"]\n'), db,
              workers=1, progress=False)
    proc = subprocess.run(f"{sys.executable} -m stlopt.cli summary {db} --format csv | head -1",
                          shell=True, capture_output=True, text=True, timeout=120)
    assert proc.stdout.startswith("study,optimizer,metric")
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr


def test_a_missing_extra_names_its_install_command(monkeypatch):
    from stlopt.extras import MissingExtraError
    from stlopt.optim import make_optimizer

    monkeypatch.setitem(sys.modules, "botorch", None)  # import botorch now fails
    with pytest.raises(MissingExtraError, match=r"pip install 'stlopt\[bo\]'"):
        make_optimizer("bo-botorch", 3, seed=0)
    make_optimizer("bo", 3, seed=0)  # bo and cbo need no extra
    monkeypatch.setitem(sys.modules, "cma", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'stlopt\[cma\]'"):
        make_optimizer("cma", 3, seed=0)


def test_report_properties_file_must_exist(tmp_path, capsys):
    fails(capsys, ["report", str(tmp_path / "r.db"), "-o", str(tmp_path / "rep"),
                   "--properties", str(tmp_path / "props.json")],
          "no properties file", "stlopt properties --out")


def test_red_team_round_two(tmp_path, capsys):
    """Found by the second hostile pass: a long inline formula read as a file name, a plot
    of an unsupported kind, duplicated options, outputs checked only after the work."""
    long_spec = " & ".join(["x > 0"] * 60)
    csv = tmp_path / "t.csv"
    csv.write_text("t,x\n0,1\n1,2\n")
    assert main(["eval", long_spec, str(csv)]) == 0
    capsys.readouterr()
    fails(capsys, ["eval", "!" * 330 + "x > 0", str(csv)], "nesting deeper than 100 levels")
    fails(capsys, ["simulate", TASK, "--plot", str(tmp_path / "p.txt")], "ending in .png")
    fails(capsys, ["simulate", TASK, "--params", "d1=1,d1=2"], "gives d1 twice")
    fails(capsys, ["eval", SPEC, NOMINAL, "--bounds", "x=0:1", "--bounds", "x=0:2"],
          "channel 'x' twice")
    fails(capsys, ["properties", "--samples", "1", "--out", str(tmp_path)], "is a folder")
    from stlopt.report.html import ReportError, _table_one

    bad = tmp_path / "props.json"
    for text in ('{"a": 1}', '[{"metric": "x"}]', "not json"):
        bad.write_text(text)
        with pytest.raises(ReportError, match="not a properties file"):
            _table_one(bad)


def test_a_study_whose_runs_fail_exits_1(tmp_path, capsys, monkeypatch):
    # a plug-in simulator that breaks at run time (imported by name, run inline)
    (tmp_path / "broken_sim.py").write_text(
        "from stlopt.envs.planar import PlanarEnv\n"
        "class Broken(PlanarEnv):\n"
        "    def run(self, params, seed=None):\n"
        "        raise RuntimeError('the simulator lost its licence')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    from stlopt.envs import ENVIRONMENTS
    from stlopt.tasks import paper_task

    # the plug-in registers on first use: undone after this test, not left to later ones
    monkeypatch.setattr(ENVIRONMENTS, "_entries", dict(ENVIRONMENTS._entries))
    task = tmp_path / "b.toml"
    task.write_text(paper_task().text.replace('environment = "planar"',
                                              'environment = "broken_sim:Broken"', 1))
    study = tmp_path / "s.toml"
    study.write_text('[study]\nname = "f"\ntask = "b.toml"\nbudget = 2\nseeds = 1\n'
                     'metrics = ["space"]\noptimizers = ["random"]\n')
    assert main(["study", str(study), "--db", str(tmp_path / "r.db"), "--no-progress",
                 "--executor", "inline"]) == 1
    out = capsys.readouterr().out
    assert "1 run(s) failed" in out and "RuntimeError raised outside stlopt: the simulator " \
        "lost its licence at broken_sim.py:4" in out


def test_a_study_with_nothing_a_metric_can_evaluate_says_so(tmp_path, capsys):
    task = tmp_path / "u.toml"
    from stlopt.tasks import paper_task

    task.write_text(paper_task().text.replace("F[13, 15] C", "(x > 0 U[0, 1] y > 0)"))
    study = tmp_path / "s.toml"
    study.write_text('[study]\nname = "f"\ntask = "u.toml"\nbudget = 2\nseeds = 1\n'
                     'metrics = ["avg"]\noptimizers = ["random"]\n')
    fails(capsys, ["study", str(study), "--db", str(tmp_path / "r.db"), "--no-progress"],
          "has no run to do", "avg on paper")


def test_cli_messages_name_flags_not_python_keywords(tmp_path, capsys):
    from stlopt.cli import main

    uneven = tmp_path / "u.csv"
    uneven.write_text("t,x\n0,1\n0.1,2\n0.25,3\n")
    assert main(["eval", "x > 0", str(uneven)]) == 1
    assert "pass --resample DT to interpolate" in capsys.readouterr().err
    no_time = tmp_path / "n.csv"
    no_time.write_text("a,x\n0,1\n")
    assert main(["eval", "x > 0", str(no_time)]) == 1
    err = capsys.readouterr().err
    assert "--time-column" in err and "time_column=" not in err
    short = tmp_path / "s.csv"
    short.write_text("t,x\n0,1\n0.5,2\n")
    assert main(["eval", "F[0, 5] x > 0", str(short)]) == 1
    err = capsys.readouterr().err
    assert "or --at all for the clipped signal" in err and "at='all'" not in err


def test_simulate_names_a_short_episode_without_suggesting_eval_flags(tmp_path, capsys):
    text = (ROOT / "src" / "stlopt" / "tasks" / "suite" / "obstacle.toml").read_text()
    task = tmp_path / "long.toml"
    task.write_text(text.replace("G[0, 16] !O & F[10, 14] G[0, 1] GOAL", "G[0, 30] !O"))
    err = fails(capsys, ["simulate", str(task)], "needs samples up to 30 s",
                "lengthen the episode")
    assert "--at" not in err


def test_optimize_refuses_threads_below_one(capsys):
    fails(capsys, ["optimize", TASK, "--threads", "0"], "--threads must be at least 1, got 0")


def test_a_report_folder_is_made_only_inside_one_that_exists(tmp_path, capsys):
    fails(capsys, ["report", str(tmp_path / "r.db"), "-o", str(tmp_path / "no" / "such" / "rep")],
          "cannot make the folder", "does not exist")
    assert not (tmp_path / "no").exists()


def test_an_integer_option_is_echoed_as_written(capsys):
    err = fails(capsys, ["optimize", "obstacle", "--optimizer", "tbo", "--option", "blocks=0",
                         "--budget", "3", "--no-progress"],
                "parameter 'blocks' of optimizer 'tbo' must be an integer >= 1, got 0")
    assert "got 0.0" not in err and err.count("\n") == 1
