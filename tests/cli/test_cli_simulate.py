"""``planecal simulate``: the same CSV on a local Dask cluster as in-process; bad input exits 2."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from conftest import no_traceback
from conftest import run_cli as run


def _table(out: str) -> str:
    return "\n".join(line for line in out.splitlines() if not line.startswith("-> "))


def test_two_workers_give_the_same_csv_and_table(tmp_path):
    a, b, c = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "c.csv"
    code, out1, err1 = run("simulate", "zhang2003-fig1", "--trials", "2", "--seed", "3", "--csv", a)
    assert code == 0, err1
    code, out2, err2 = run("simulate", "zhang2003-fig1", "--trials", "2", "--seed", "3", "--csv", b, "--workers", "2")
    assert code == 0, err2
    assert a.read_bytes() == b.read_bytes() and _table(out1) == _table(out2)
    assert "Dask: local cluster of 2 worker process(es); dashboard http" in err2
    # progress over the whole sweep; stderr is a pipe here: no bar, one closing line (it was a bar line per tenth)
    assert [line for line in err1.splitlines()] == [next(iter(err1.splitlines()))]
    assert err1.startswith("zhang2003-fig1: 30 trials done in ") and "[" not in err1
    assert [line for line in err2.splitlines() if "trials" in line][0].startswith("zhang2003-fig1: 30 trials done in ")
    assert sum("trials" in line for line in err2.splitlines()) == 1
    # chunking changes nothing either; -q prints nothing
    code, out3, err3 = run("simulate", "zhang2003-fig1", "--trials", "2", "--seed", "3", "--csv", c, "--chunk-size",
                           "7", "-q")
    assert code == 0 and out3 == "" and err3 == "" and c.read_bytes() == a.read_bytes()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("args,message", [
    (["--seed", "-1"], "--seed must be a non-negative integer, got -1"),
    (["--trials", "0"], "--trials must be at least 1, got 0"),
    (["--chunk-size", "0"], "--chunk-size must be at least 1"),
    (["--workers", "0"], "--workers must be at least 1"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "not both"),
    (["--scheduler", "tcp://127.0.0.1:PORT"], "no Dask scheduler answers at tcp://127.0.0.1:"),
])
def test_bad_input_exits_2_and_writes_nothing(tmp_path, args, message):
    args = [s.replace("PORT", str(_free_port())) for s in args]
    out = tmp_path / "t.csv"
    code, stdout, err = run("simulate", "zhang2003-fig1", "--trials", "1", "--csv", out, *args)
    no_traceback(err)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert lines[0].startswith("error: ") and message in lines[0]
    assert all(s.startswith(("error: ", "hint: ")) for s in lines)
    assert not out.exists() and stdout == ""


def test_force_without_csv_is_refused():
    code, stdout, err = run("simulate", "zhang2003-fig1", "--trials", "1", "--force")
    no_traceback(err)
    assert code == 2 and "--force has no effect without --csv" in err and stdout == "", err


def test_unknown_experiment_and_existing_csv(tmp_path):
    code, _, err = run("simulate", "zhang2003-fig9")
    assert code == 2 and "unknown experiment 'zhang2003-fig9'" in err and "zhang2003-table1" in err
    out = tmp_path / "t.csv"
    out.write_text("keep")
    code, _, err = run("simulate", "zhang2003-fig1", "--trials", "1", "--csv", out)
    assert code == 2 and "exists" in err and out.read_text() == "keep"


def test_without_dask_the_workers_option_names_the_extra(tmp_path):
    """Dask's import is made to fail, as on a machine without planecal[distributed]."""
    code = ("import sys; sys.modules['distributed'] = None; sys.modules['dask'] = None\n"
            "from planecal.cli.main import main\n"
            f"sys.exit(main(['simulate', 'zhang2003-fig1', '--trials', '1', '--workers', '2', '--csv', "
            f"{str(tmp_path / 'x.csv')!r}]))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    no_traceback(p.stderr)
    assert p.returncode == 2
    first = p.stderr.strip().splitlines()[0]
    assert first.startswith("error: ") and "planecal[distributed]" in first
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize("name,reference", [
    # the benchmarks' calls behind docs/data (zhang2003_experiments.py: master seed 2003 + 3 for fig2b;
    # bench_rig.py experiments: the sigmas with 0 and the function's seed; weima1994_experiments.py: 1994)
    ("zhang2003-fig2-fixed-y0", "z.to_csv(z.fig2(trials=1, seed=2006, reading='fixed-y0'))"),
    ("ueshiba2003-fig5", "U.to_csv(U.fig5(trials=1, sigmas=(0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5)))"),
    ("weima1994-explicit", "w.to_csv(w.run_3d(1, 1994, calibration=('Dis62', 'Dis71'), "
                           "methods=('Mmatrix', 'CMmatrix', 'Classic'), config=w.VARIANTS['decentered']))"),
])
def test_without_seed_the_cli_runs_the_trials_of_the_committed_table(tmp_path, name, reference):
    """`planecal simulate NAME --trials T` without --seed is the benchmark's run behind docs/data/NAME.csv
    (was seed 0 for every experiment: no command line reproduced a committed table)."""
    from planecal.sim.experiments import ueshiba2003 as U  # noqa: F401
    from planecal.sim.experiments import weima1994 as w  # noqa: F401
    from planecal.sim.experiments import zhang2003 as z  # noqa: F401

    out = tmp_path / "t.csv"
    code, _, err = run("simulate", name, "--trials", "1", "--csv", out, "-q")
    assert code == 0, err
    assert out.read_text(encoding="utf-8") == eval(reference)


def test_help_names_the_default_trials_and_seed():
    """--help said "100 for zhang2003-*" only (weima1994-* run 3) and "--seed ... default 0"."""
    code, out, _ = run("simulate", "--help")
    text = " ".join(out.split())
    assert code == 0
    assert "3 for weima1994-*" in text and "100 for zhang2003-* and ueshiba2003-*" in text
    assert "the experiment's own, the seed of its table in docs/data" in text and "default 0" not in text
