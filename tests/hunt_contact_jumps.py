"""Deeper hunt for jumps in the contact potential than the CI property test runs.

    python tests/hunt_contact_jumps.py --states 40 --steps 2000 --seed 1

For every pair of library shapes (and each shape against a long and a short wall): random
touching states, F = −∇U by central differences at each, and random paths from each along
which U must change by the trapezoid −½(F_a + F_b)·Δq (tests/test_contact_potential.py
explains the bounds). Prints the worst case of each pair; exits 1 if any fails.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from contact_probe import gradient_error  # noqa: E402
from test_contact_potential import _probes, _touching_states  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=40, help="touching states per pair")
    ap.add_argument("--steps", type=int, default=2000, help="steps of each path")
    ap.add_argument("--step", type=float, default=2e-5, help="path step [length, rad]")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    failed = 0
    for name, probe in _probes():
        worst_grad = worst_jump = 0.0
        for state in _touching_states(probe, rng, args.states):
            err, scale = gradient_error(probe, state)
            worst_grad = max(worst_grad, err / scale)
            q = np.array(state)
            direction = rng.normal(size=len(q))
            direction[:3 if len(q) == 6 else 0] = 0.0
            direction *= args.step / np.linalg.norm(direction)
            energy, forces, code = probe.evaluate(q)
            for _ in range(args.steps):
                e_next, f_next, code = probe.evaluate(q + direction)
                if code != 0:
                    break
                miss = abs(e_next - energy + 0.5 * (forces + f_next) @ direction)
                worst_jump = max(worst_jump, miss / max(energy, e_next, 1e-12))
                q, energy, forces = q + direction, e_next, f_next
        bad = worst_grad > 1e-6 or worst_jump > 1e-3
        failed += bad
        print(f"{name:22s} |F+∇U|/|F| ≤ {worst_grad:.1e}   step miss/U ≤ {worst_jump:.1e}"
              + ("   FAIL" if bad else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
