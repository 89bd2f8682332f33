"""``python -m sph4_env.planner``: plan one straight path with the paper's generator and print it.

    python -m sph4_env.planner --q-initial 100 120 110 30 --q-goal 10 40 -15 120 --n-div 10 [--json] [--report]

Paper units (degrees for q1, q3; mm for q2, q4). Prints the plan's table (or ``--json``: :meth:`Plan.to_json`,
with ``"report"`` under ``--report``: :func:`~sph4_env.planner.plan_report`); exit status 1 if the path is
infeasible, 2 for bad arguments.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence

from ..arm import ArmSpec
from ..cli import ArgumentParser
from .straight_path import Plan, plan, plan_report


def _format_table(p: Plan) -> str:
    head = ["x_p", "y_p", "z_p", "q1(deg)", "q2(mm)", "q3(deg)", "q4(mm)", "x_t", "y_t", "z_t"]
    lines = ["  ".join(f"{h:>10}" for h in head)]
    for r in p.rows_paper_units():
        vals = [r["x"], r["y"], r["z"], r["q1"], r["q2"], r["q3"], r["q4"], r["xt"], r["yt"], r["zt"]]
        lines.append("  ".join(f"{v:10.4f}" for v in vals))
    q_i = ArmSpec.to_paper_units(p.q_initial)
    lines.append(f"q_initial used = [{q_i[0]:.4f}° {q_i[1]:.4f} {q_i[2]:.4f}° {q_i[3]:.4f}]; "
                 + (f"re-planned, q3_new = {math.degrees(p.q3_new):.4f}°" if p.replanned else "not re-planned"))
    lines.append("feasible" if p.feasible else f"NOT FEASIBLE: {p.reason}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(
        prog="python -m sph4_env.planner",
        description="The paper's geometric straight-path generator (degrees for q1, q3; mm for q2, q4).",
    )
    parser.add_argument("--q-initial", nargs=4, type=float, required=True, metavar=("Q1", "Q2", "Q3", "Q4"))
    parser.add_argument("--q-goal", nargs=4, type=float, required=True, metavar=("Q1", "Q2", "Q3", "Q4"))
    parser.add_argument("--n-div", type=int, required=True, help="number of subintervals n_d (>= 1)")
    parser.add_argument("--json", action="store_true", help="print the plan as JSON")
    parser.add_argument("--report", action="store_true", help="add what the plan does to a real arm")
    args = parser.parse_args(argv)
    try:
        p = plan(ArmSpec.from_paper_joints(args.q_initial), ArmSpec.from_paper_joints(args.q_goal), args.n_div)
    except ValueError as err:
        parser.error(str(err))
    report = plan_report(p) if args.report else None
    if args.json:
        out = p.to_json()
        if report is not None:
            out["report"] = report
        json.dump(out, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(_format_table(p))
        if report is not None:
            print(json.dumps(report, indent=1))
    return 0 if p.feasible else 1


if __name__ == "__main__":
    raise SystemExit(main())
