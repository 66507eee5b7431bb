"""One object decomposed again at other CoACD settings, and its hulls measured against its visual mesh.

The shipped decompositions use ``harness.sim.assets.DEFAULT_PARAMS``, or an object's own settings over them
(its catalogue ``decomposition`` table); ``python -m harness assets fidelity``
says where their hulls stand outside what the camera renders. This says what finer settings would buy and
cost, one object at a time, without touching the shipped assets: the same pipeline (repair, decimate,
CoACD), the same visual mesh, only the decomposition changed.

    python bench/finer_hulls.py 025_mug --settings 0.08:16 0.04:32 0.02:64
"""

from __future__ import annotations

import own_checkout  # noqa: F401  (first: this checkout's harness)

import argparse
import time
from dataclasses import replace

from harness.sim import assets
from harness.sim.collision_fidelity import object_departure


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("object", help="a catalogue object, e.g. 025_mug")
    parser.add_argument("--settings", nargs="+", default=["0.08:16", "0.04:32", "0.02:64"], metavar="THRESHOLD:HULLS",
                        help="CoACD concavity threshold and most hulls, each pair one decomposition")
    args = parser.parse_args()
    spec = assets.catalog()[args.object]
    shipped = assets.load_object(spec)
    mesh = assets.decimate(assets.repair(assets.load_source(spec), spec.name, spec.scale),
                           spec.params().target_faces)
    for setting in args.settings:
        threshold, most = setting.split(":")
        params = replace(spec.params(), threshold=float(threshold), max_hulls=int(most))
        start = time.perf_counter()
        hulls = assets.decompose(mesh, params)
        took = time.perf_counter() - start
        found = object_departure(replace(shipped, hulls=tuple(hulls)))
        print(f"{args.object}: concavity {threshold}, at most {most} hulls: {len(hulls)} hulls in {took:.0f} s; "
              f"hull in front in {100 * found.share(found.hull_in_front):.1f} % of the rays, "
              f"by more than 2 cm in {100 * found.share(found.deep_in_front):.1f} %, "
              f"visual only in {100 * found.share(found.visual_only):.2f} %", flush=True)


if __name__ == "__main__":
    main()
