"""Tune on "the car" by ask and tell, with vpbo's simulator playing the car.

The loop a team runs at the track, with the driving done by the simulator: `vpbo ask` proposes θ,
the "car" drives the params file and writes its lap log, `vpbo tell` scores it. The commands are
called as a team's script would call them, as separate `vpbo` processes.

Usage: python examples/simulated_car.py RUN_DIR [EVALUATIONS] [OUTSTANDING]

With OUTSTANDING = 1 (the default) and the settings of examples/car_tuning.yaml, RUN_DIR ends
with the log `vpbo tune four_corners --config examples/car_tuning.yaml --workers 1 --iterations
EVALUATIONS` writes, record for record.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from vpbo.planner import load_stage_functions
from vpbo.planner.theta import ParamsFile
from vpbo.race import make_controller, make_setup, run_race
from vpbo.track import load_track
from vpbo.tuning import TuningProblem, TuningSettings, write_lap_log

HERE = Path(__file__).resolve().parent
VPBO = [sys.executable, "-c", "from vpbo.cli import main; main()"]


def vpbo(*args: str) -> str:
    """Run a `vpbo` command; its standard output."""
    return subprocess.run([*VPBO, *args], check=True, capture_output=True, text=True).stdout


def drive(params: Path, log_path: Path, settings: TuningSettings) -> list[str]:
    """The car: race θ of a params file on the simulator and write the lap log; the arguments of `vpbo tell`."""
    setup = make_setup(load_track("four_corners"), "vpmpcc", options=settings.setup)
    problem = TuningProblem.from_settings(setup, settings)
    funcs = load_stage_functions(setup.spec.formulation, setup.spec.friction_aware, compile=problem.compile,
                                 model=setup.spec.model, regularization=setup.spec.regularization)
    planner = make_controller(setup, ParamsFile.load(params).theta, funcs=funcs)
    log = run_race(planner, setup.make_simulator(problem.simulator), setup.track, setup.reference, problem.race)
    write_lap_log(log, log_path)
    failure = log.laps[-1].failure if log.laps else None
    return ["--lap-log", str(log_path)] + (["--failed", failure] if failure else [])


def main(run: Path, evaluations: int = 12, outstanding: int = 1) -> None:
    config = HERE / "car_tuning.yaml"
    settings = TuningSettings.from_yaml(config)
    first = ["--track", "four_corners", "--config", str(config)] if not (run / "car.json").exists() else []
    told = 0
    while told < evaluations:
        count = min(outstanding, evaluations - told)
        lines = vpbo("ask", str(run), *first, "--count", str(count)).splitlines()
        first = []
        for line in lines:
            if not line[:1].isdigit():
                continue
            pid, params = line.split()[:2]
            result = vpbo("tell", str(run), pid, *drive(Path(params), run / f"lap_{pid}.csv", settings))
            print(result.splitlines()[0])
            told += 1
    print(vpbo("ask", str(run), "--count", "0"))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(Path(sys.argv[1]), *(int(a) for a in sys.argv[2:4]))
