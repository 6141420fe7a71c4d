"""Race the shipped VPMPCC parameters on four_corners for a few laps and print Table II metrics.

Usage: python examples/race_four_corners.py [LAPS]
"""

from __future__ import annotations

import sys

import vpbo


def main(laps: int = 3) -> dict[str, object]:
    track = vpbo.load_track("four_corners")
    setup = vpbo.make_setup(track, "vpmpcc")
    planner = vpbo.make_controller(setup, vpbo.default_params("vpmpcc", "four_corners").theta)
    log = vpbo.run_race(planner, setup.make_simulator(), track, setup.reference, vpbo.RaceConfig(laps=laps))
    summary = log.summary()
    limit_vp = setup.limits.length / setup.limits.lap_time
    print(f"limits lap {setup.limits.lap_time:.2f} s; vpmpcc lap {summary['mean_lap_time']:.2f} s, "
          f"mean vp {100 * summary['mean_vp'] / limit_vp:.1f} % of the limits, "
          f"{summary['laps_completed']}/{laps} laps")
    return summary


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
