"""The OMPL import fix, the command line and OMPL's Benchmark on belief problems."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ompl_belief.cli import main
from ompl_belief.problem import save_problem
from ompl_belief.scenes import default_problem


def run_python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)


def test_import_maps_one_libompl_and_exits_cleanly():
    out = run_python("import ompl_belief\n"
                     "from ompl_belief._ompl import mapped_libompl, ob\n"
                     "s = ob.RealVectorStateSpace(2)\n"
                     "print(len(mapped_libompl()))")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "1"


def test_importing_ompl_first_warns():
    out = run_python("import warnings; warnings.simplefilter('always')\n"
                     "import ompl\nompl.dll_loader = lambda lib, path: None\n"
                     "import ompl.util\nimport ompl_belief")
    assert "imported before ompl_belief" in out.stderr


def test_doctor_reports_ok(capsys):
    assert main(["doctor"]) == 0
    text = capsys.readouterr().out
    assert "1 copy mapped" in text and "status      ok" in text


def test_plan_command_writes_path_and_plot(tmp_path, capsys):
    problem_file = save_problem(default_problem(), tmp_path / "p.yaml")
    out_json = tmp_path / "path.json"
    out_png = tmp_path / "path.png"
    code = main(["plan", str(problem_file), "--nodes", "600", "--time", "20", "--seed", "3",
                 "--out", str(out_json), "--plot", str(out_png), "--quiet"])
    assert code == 0
    data = json.loads(out_json.read_text())
    assert data["solved"] and len(data["means"]) >= 2
    assert np.isclose(data["cost"], data["length"] + default_problem().alpha
                      * data["info_gain_nats"])
    assert out_png.stat().st_size > 10_000
    assert "verified" in capsys.readouterr().out


def test_plan_command_bad_file_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: ompl-belief/problem@1\nworkspace: {lo: [0, 0], hi: [1, 1]}\n"
                   "start: {mean: [0.1, 0.1], cov: [[1, 2], [2, 1]]}\n"
                   "target: {lo: [0.8, 0.8], hi: [0.9, 0.9]}\nalpha: 0.1\nW: 1.0e-3\n"
                   "confidence: 0.9\n")
    assert main(["plan", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "start.cov" in err and "positive definite" in err


def test_cli_rejects_non_positive_time():
    with pytest.raises(SystemExit):
        main(["plan", "x.yaml", "--time", "0"])


@pytest.mark.slow
def test_demo_command_end_to_end(tmp_path):
    out = tmp_path / "demo.png"
    assert main(["demo", "--out", str(out), "--quiet"]) == 0
    assert out.stat().st_size > 20_000


def test_demo_command_small_budget(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert main(["demo", "--out", str(out), "--nodes", "400", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert text.count("verified") == 3
    assert out.stat().st_size > 20_000


def test_ompl_benchmark_runs_python_planner_and_writes_log(tmp_path):
    """OMPL's Benchmark drives RI-RRT* and RRT* on the same belief problem."""
    from ompl_belief._ompl import ot
    from ompl_belief.planner import RIRRTstar
    from ompl_belief.planning import make_simple_setup
    from ompl_belief._ompl import og

    setup = make_simple_setup(default_problem(), planner=None, seed=5)
    bench = ot.Benchmark(setup.ss, "belief-smoke")
    ri = RIRRTstar(setup.si)
    rrt = og.RRTstar(setup.si)
    bench.addPlanner(ri)
    bench.addPlanner(rrt)
    req = ot.Benchmark.Request()
    req.maxTime = 0.5
    req.runCount = 1
    req.displayProgress = False
    req.saveConsoleOutput = False
    bench.benchmark(req)
    log = tmp_path / "smoke.log"
    bench.saveResultsToFile(str(log))
    text = Path(log).read_text()
    assert "RIRRTstar" in text and "RRTstar" in text
    assert "belief-smoke" in text
