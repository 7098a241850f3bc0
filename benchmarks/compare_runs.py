"""Are two versions of pamsim bit-identical on the runs that matter? Dump, then diff.

``dump`` writes the states, commands and outputs of the four Table II runs and of the
model-based controllers (feedforward, sliding mode, adaptive on the sine and the square;
stiffness on a 3/3 pair) to an ``.npz`` file; ``diff`` prints the largest absolute
difference of each array between two dumps (0.0 where bit-identical). Run the dump in each
tree (``PYTHONPATH=<tree>/src``) with an empty kernel cache each, on one machine:

    NUMBA_CACHE_DIR=$(mktemp -d) PYTHONPATH=/tmp/old/src python benchmarks/compare_runs.py dump old.npz
    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/compare_runs.py dump new.npz
    python benchmarks/compare_runs.py diff old.npz new.npz
"""
from __future__ import annotations

import argparse

import numpy as np


def dump(path: str) -> None:
    from pamsim import KneeParams, SineReference, SquareReference, simulate
    from pamsim.controllers import CONTROLLERS
    from pamsim.params import ValveParams
    try:
        from pamsim.scenarios import paper_scenarios
    except ImportError:  # a version before it moved there
        from pamsim.studies.paper import paper_scenarios

    out = {}
    for name, scenario in paper_scenarios().items():
        result = scenario.run()
        out[f"table2-{name}-states"], out[f"table2-{name}-commands"] = (result.states,
                                                                        result.commands)
        out[f"table2-{name}-outputs"] = result.outputs
    for kind in ("pid-feedforward", "sliding-mode", "adaptive", "stiffness"):
        plant = KneeParams(valve=ValveParams(layout="3/3-pair")) if kind == "stiffness" \
            else KneeParams()
        for name, reference in (("sine", SineReference()), ("square", SquareReference())):
            result = simulate(plant, CONTROLLERS[kind].PARAMS(), reference, duration=3.0)
            out[f"{kind}-{name}-states"], out[f"{kind}-{name}-commands"] = (result.states,
                                                                            result.commands)
    np.savez(path, **out)
    print(f"wrote {len(out)} arrays to {path}")


def diff(first: str, second: str) -> None:
    a, b = np.load(first), np.load(second)
    for key in a.files:
        if key not in b.files or a[key].shape != b[key].shape:
            print(f"{key:40s} missing or of another shape in {second}")
            continue
        print(f"{key:40s} {float(np.max(np.abs(a[key] - b[key]))):.3g}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("dump").add_argument("path")
    both = sub.add_parser("diff")
    both.add_argument("first")
    both.add_argument("second")
    args = parser.parse_args()
    dump(args.path) if args.command == "dump" else diff(args.first, args.second)


if __name__ == "__main__":
    main()
