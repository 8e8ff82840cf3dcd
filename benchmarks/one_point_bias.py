"""Is the 1-pt solution (E12–E14) biased under depth noise? A Monte Carlo.

One feature at depth ``z`` and bearing ``phi`` from the optical axis, seen before and
after a straight step of ``--step`` m; both frames' depths get independent Gaussian
noise of ``--sigma`` m, and ``x`` carries it as a back-projection does (``x = z tan φ``).
Printed: the mean and median 1-pt distance over ``--draws`` draws against the true step,
with the mean's standard error. A bias here would be E12–E14's own nonlinearity (what
``README.md`` asks of the unweighted mean's bias with a wide camera); the selection of
matches by the E22 regions and any correlated noise are left out on purpose.

    python benchmarks/one_point_bias.py [--step 0.013] [--sigma 0.005 0.019]
        [--draws 400000] [--seed 0]
"""

from __future__ import annotations

import argparse

import numpy as np

from vo_eval.vo.kinematics import predict_features, solve_one_point


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--step", type=float, default=0.013, help="true step, m")
    parser.add_argument("--sigma", type=float, nargs="+", default=[0.005, 0.019],
                        help="depth noise per frame, m")
    parser.add_argument("--draws", type=int, default=400_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.draws < 100 or not np.isfinite(args.step) or min(args.sigma) < 0:
        parser.error("--draws at least 100, a finite --step, --sigma >= 0")
    rng = np.random.default_rng(args.seed)
    print(f"true step {args.step * 1000:.1f} mm, {args.draws} draws a row; mm")
    print(f"{'z m':>4} {'phi deg':>7} {'sigma':>6} {'mean':>8} {'± s.e.':>7} {'median':>8}")
    for z in (1.0, 2.0, 3.0):
        for phi_deg in (0, 20, 40, 50):
            p0 = np.array([[z * np.tan(np.radians(phi_deg)), z]])
            p1 = predict_features(p0, args.step, 0.0)
            for sigma in args.sigma:
                d0, d1 = rng.normal(0.0, sigma, (2, args.draws))
                q0 = np.column_stack([p0[0, 0] * (1 + d0 / p0[0, 1]), p0[0, 1] + d0])
                q1 = np.column_stack([p1[0, 0] * (1 + d1 / p1[0, 1]), p1[0, 1] + d1])
                sol = solve_one_point(q0, q1)
                length = sol.L_m[sol.valid] * 1000
                se = length.std() / np.sqrt(length.size)
                print(f"{z:4.1f} {phi_deg:7d} {sigma * 1000:6.1f} {length.mean():8.3f} "
                      f"{se:7.3f} {np.median(length):8.3f}")


if __name__ == "__main__":
    main()
