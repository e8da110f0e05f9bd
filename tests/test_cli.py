import json

import numpy as np
import pytest

from stlopt.cli import main

SPEC = "A := 0.6 < x < 0.7;\nF[1,2] A & G[0,1] y < 1"


@pytest.fixture
def csv(tmp_path):
    t = np.arange(0, 3.01, 0.5)
    x = np.array([0.5, 0.55, 0.6, 0.65, 0.62, 0.5, 0.4])
    y = np.zeros_like(t)
    path = tmp_path / "trace.csv"
    path.write_text("t,x,y\n" + "\n".join(f"{a},{b},{c}" for a, b, c in zip(t, x, y,
                                                                            strict=True)))
    return path


def test_eval_table_and_json(tmp_path, csv, capsys):
    spec = tmp_path / "task.stl"
    spec.write_text(SPEC)
    assert main(["eval", str(spec), str(csv)]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[2].split() == ["space", "0.05"]
    assert "satisfied: yes" in out
    assert main(["eval", SPEC, str(csv), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["metrics"]["space"]["robustness"] == pytest.approx(0.05)
    assert data["satisfied"] is True and data["horizon"] == 2.0 and data["samples"] == 7


def test_eval_signal_to_file(tmp_path, csv, capsys):
    out = tmp_path / "sig.csv"
    assert main(["eval", "F[0,0.5] x > 0.6", str(csv), "--at", "all", "--out", str(out)]) == 0
    rows = out.read_text().splitlines()
    assert rows[0] == "t,space,satisfied,complete"
    assert len(rows) == 8
    assert rows[1].split(",") == ["0", "-0.05", "0", "1"]
    assert rows[-1].split(",")[-1] == "0"  # the last sample lacks the full horizon
    assert "wrote 7 samples" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["eval", "F[0,1) x > 0", "{csv}"],
         "stlopt: error: spec:1:6: unexpected ')'; expected one of ']', ',', ':'\n"
         "  F[0,1) x > 0\n       ^\n"),
        (["eval", "F[0,1] z > 0", "{csv}"],
         "stlopt: error: unknown channel 'z' in the specification; the trace has channels: x, y\n"),
        (["eval", "x > 0", "{csv}", "--metric", "lsee"],
         "stlopt: error: unknown metric 'lsee'"),
        (["eval", "x > 0", "{csv}", "--param", "k"],
         "stlopt: error: --param takes NAME=VALUE, got 'k'\n"),
        (["eval", "x > 0", "{csv}", "--out", "f.csv"],
         "stlopt: error: --out writes the robustness signal: use it with --at all\n"),
        (["eval", "x > 0"], "stlopt: error: the following arguments are required: trace "
                            "(see `stlopt eval --help`)\n"),
        (["eval", "F[0,9] x > 0", "{csv}"], "stlopt: error: the trace ends at 3 s"),
    ],
)
def test_eval_errors_exit_1_with_one_message(csv, capsys, argv, message):
    argv = [a.format(csv=csv) for a in argv]
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert captured.err.startswith(message)
    assert "Traceback" not in captured.err and captured.out == ""


def test_episodes_prints_the_paper_table(capsys):
    assert main(["demo"]) == 0  # the old name still works, and says it is the old name
    assert "now `stlopt episodes`" in capsys.readouterr().err
    assert main(["episodes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    space = next(line for line in lines if line.startswith("space"))
    nominal, satisfying = map(float, space.split()[1:])
    assert nominal < 0 < satisfying
    assert next(line for line in lines if line.startswith("satisfied")).split()[1:] == ["no",
                                                                                         "yes"]


def test_simulate_planar_with_plot(tmp_path, capsys):
    png = tmp_path / "ep.png"
    assert main(["simulate", "src/stlopt/tasks/paper.toml", "--params",
                 "d1=3.5,d2=5.5,x1=0.65,y1=0.2,x2=0.4,y2=0,x3=0.6,y3=-0.2",
                 "--plot", str(png), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["satisfied"] is True and data["environment"] == "planar"
    assert list(data["metrics"]) == ["space", "time", "lse", "smooth", "agm", "avg", "new"]
    assert data["metrics"]["space"] == pytest.approx(0.05, abs=1e-3)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert main(["simulate", "src/stlopt/tasks/paper.toml", "--nominal"]) == 0
    assert "satisfied: no" in capsys.readouterr().out


def test_simulate_errors(capsys):
    assert main(["simulate", "src/stlopt/tasks/paper.toml", "--params", "d1=99"]) == 1
    assert "parameter d1 = 99 is outside its bounds [1, 8]" in capsys.readouterr().err
    assert main(["simulate", "src/stlopt/tasks/paper.toml", "--params", "d1"]) == 1
    assert "--params takes NAME=VALUE" in capsys.readouterr().err
    assert main(["simulate", "src/stlopt/tasks/paper.toml", "--render", "x.png"]) == 1
    assert "--render needs an environment that renders (panda)" in capsys.readouterr().err


def test_simulate_panda_render(tmp_path, capsys):
    png = tmp_path / "arm.png"
    assert main(["simulate", "src/stlopt/tasks/paper.toml", "--env", "panda", "--nominal",
                 "--render", str(png)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("paper on panda: d1=5") and "satisfied: no" in out
    assert png.stat().st_size > 20_000


def test_optimize_with_db_and_resume(tmp_path, capsys):
    db = tmp_path / "o.db"
    argv = ["optimize", "src/stlopt/tasks/paper.toml", "--metric", "smooth", "--optimizer",
            "cma", "--seed", "0", "--db", str(db), "--no-progress"]
    assert main([*argv, "--budget", "8"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("cma on paper (planar), metric smooth, seed 0: 8 evaluations")
    assert "SR = " in out and "TS = " in out
    # another budget is another run: refused on the same study, never mixed into it
    assert main([*argv, "--budget", "20", "--json"]) == 1
    assert "budget: 8 -> 20" in capsys.readouterr().err
    # stopped at its 7th evaluation (as by a crash), then resumed from the command line
    import stlopt

    def crash(ev):
        if ev.index == 6:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        stlopt.optimize("src/stlopt/tasks/paper.toml", metric="smooth", optimizer="cma",
                        seed=0, budget=20, db=db, study="longer", on_evaluation=crash)
    from stlopt.study.store import Store

    with Store(db) as store:
        (stopped,) = store.runs(store.study_id("longer"))
        assert len(store.evaluations(stopped["id"])) == 7
    assert main([*argv, "--budget", "20", "--json", "--study", "longer"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["values"]) == 20
    assert main(["optimize", "src/stlopt/tasks/paper.toml", "--metric", "smooth", "--optimizer",
                 "cma", "--seed", "0", "--budget", "20", "--json"]) == 0
    fresh = json.loads(capsys.readouterr().out)
    assert fresh["values"] == data["values"]  # resumed = uninterrupted
    assert main([*argv, "--option", "sigma=1"]) == 1
    assert "unknown parameter 'sigma' for optimizer 'cma'" in capsys.readouterr().err


def test_a_true_or_false_option_is_given_in_words(capsys):
    """`--option warm_start=false` reaches the optimiser as False (it was refused: the
    command line gives text, and only a bool was accepted); other words are refused."""
    from stlopt.optim import OPTIMIZERS

    spec = OPTIMIZERS["tbo"]
    argv = ["optimize", "paper", "--optimizer", "tbo", "--budget", "2", "--seed", "0",
            "--no-progress", "--json"]
    assert main([*argv, "--option", "calibrate=false", "--option", "branches=True"]) == 0
    assert json.loads(capsys.readouterr().out)["optimizer"] == "tbo"
    assert main([*argv, "--option", "calibrate=1"]) == 1
    assert "'calibrate' of optimizer 'tbo' must be true or false, got 1" in \
        capsys.readouterr().err
    resolved = spec.resolve_options({"calibrate": "false", "trend": " TRUE "})
    assert resolved["calibrate"] is False and resolved["trend"] is True
