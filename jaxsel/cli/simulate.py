"""``python -m jaxsel.simulate --out robot.npz``: write the simulated robot's raw signal log.

NPZ holds ``signals`` (runs × samples × 3), ``labels``, ``run``, ``condition``, ``load_kg``,
``wall_angle_deg``, ``sample_rate_hz``; CSV is the long table that ``--signals`` reads back
(one row a sample: run, condition, load_kg, wall_angle_deg, label, ax, ay, az).
"""

from __future__ import annotations

import dataclasses

from jaxsel.agents.config import check_seed
from jaxsel.cli.common import ArgumentParser, HelpFormatter, cli_main
from jaxsel.data import sim
from jaxsel.errors import JaxselError
from jaxsel.io.atomic import check_writable
from jaxsel.io.tables import write_simulation_csv, write_simulation_npz


@cli_main
def main(argv=None):
    ap = ArgumentParser(
        prog="python -m jaxsel.simulate",
        description=__doc__.splitlines()[0],
        formatter_class=HelpFormatter,
    )
    ap.add_argument("--out", required=True, help="output file (.npz or .csv)")
    ap.add_argument(
        "--format",
        choices=["npz", "csv"],
        help="output format (default: from --out's suffix, else npz)",
    )
    ap.add_argument("--seed", type=int, default=0, help="random seed (same seed, same signals)")
    ap.add_argument(
        "--samples-per-run",
        type=int,
        default=sim.RobotParams.samples_per_run,
        help="samples per run at 100 Hz",
    )
    ap.add_argument(
        "--repeats", type=int, default=sim.RobotParams.repeats, help="repeats per condition"
    )
    args = ap.parse_args(argv)
    check_seed(args.seed)
    check_writable(args.out)
    if args.samples_per_run < 32:
        raise JaxselError(f"--samples-per-run must be at least 32, got {args.samples_per_run}")
    if args.repeats < 1:
        raise JaxselError(f"--repeats must be at least 1, got {args.repeats}")
    fmt = args.format or ("csv" if args.out.lower().endswith(".csv") else "npz")
    params = dataclasses.replace(
        sim.RobotParams(), samples_per_run=args.samples_per_run, repeats=args.repeats
    )
    data = sim.simulate(args.seed, params)
    (write_simulation_csv if fmt == "csv" else write_simulation_npz)(args.out, data)
    print(
        f"wrote {args.out}: {data['signals'].shape[0]} runs × {data['signals'].shape[1]} samples × 3 axes"
    )


if __name__ == "__main__":
    main()
