"""Where a hand squeezes a lone object, by the grasp's opening: with the pads, or with the fingers' links.

Each seed drops the object alone into the bin and ranks the oracle's candidates by its cost. Every
seventh executable one is executed from the same saved state, up to 12 a seed. At the end of the close
and of the lift, the script sums the normal force on the object: from the pads, and from the rest of
the hand. Each attempt gives one row.

    python bench/grip_by_opening.py --object 010_potted_meat_can --set train --gripper parallel --out grip.csv
    python bench/grip_by_opening.py --object all --set known --gripper parallel --seeds 2 --out known.csv
"""

from __future__ import annotations

import own_checkout  # noqa: F401  (first: this checkout's harness)

import argparse
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from harness.sim import assets
from harness.sim.world import build_world
from harness.trials.conversion import image_to_world
from harness.trials.rehearsal import privileged_truth
from policies.oracle import OraclePolicy

OPENING_BINS_M = (0.0, 0.06, 0.08, 0.10, 0.12, 0.2)


def squeeze(scene, pads: np.ndarray, hand: np.ndarray, obj: np.ndarray) -> tuple[float, float]:
    """Normal force on the object (N) from the pads, and from the rest of the hand."""
    import mujoco  # after harness, which chose the renderer before MuJoCo loaded

    data, force, pad_n, link_n = scene.data, np.zeros(6), 0.0, 0.0
    for c in range(data.ncon):
        a, b = data.contact.geom[c]
        other = b if obj[a] else a if obj[b] else -1
        if other >= 0 and hand[other]:
            mujoco.mj_contactForce(scene.model, data, c, force)
            if pads[other]:
                pad_n += abs(force[0])
            else:
                link_n += abs(force[0])
    return pad_n, link_n


def _note(forces: dict[str, tuple[float, float]], scene, pads: np.ndarray, hand: np.ndarray, obj: np.ndarray,
          phase: str) -> None:
    forces[phase] = squeeze(scene, pads, hand, obj)  # the last tick of each phase stays


def probe(name: str, group: str, gripper: str, seeds: int, per_seed: int = 12) -> pd.DataFrame:
    spec = next(o for o in assets.load_object_set(group).objects if o.name == name)
    rows = []
    for seed in range(seeds):
        with build_world([spec], gripper, rng=np.random.default_rng(seed)) as world:
            scene, executor, camera = world.scene, world.executor, world.camera
            assert executor is not None and world.gripper is not None
            jaws = world.gripper.jaws()
            observation, clean = camera.observe_with_clean_depth(rgb=False)
            truth = privileged_truth(executor, clean, observation, 0, camera.segmentation(),
                                     lambda grasps: np.ones(len(grasps)), None)  # type: ignore[arg-type]
            oracle = OraclePolicy(score="geometric")
            oracle.reset(np.random.default_rng(seed))
            found, order = oracle.candidates(observation, jaws, truth)
            geoms = scene.model.ngeom
            pads, hand = np.zeros(geoms, bool), np.zeros(geoms, bool)
            pads[executor.gripper.pad_geoms] = True
            hand[executor.gripper.geom_ids] = True
            obj = np.asarray(scene.geom_object) == 0
            start, tried = scene.save_state(), 0
            for index in order[::7]:
                conversion = image_to_world(found.grasp(int(index)), observation, jaws, scene.arena.floor_z)
                if conversion.grasp is None:
                    continue
                forces: dict[str, tuple[float, float]] = {}
                executor.on_tick = partial(_note, forces, scene, pads, hand, obj)
                try:
                    record = executor.attempt(conversion.grasp, target=0)
                finally:
                    executor.on_tick = None
                    scene.restore_state(start)
                close, lift = forces.get("close", (np.nan, np.nan)), forces.get("lift", (np.nan, np.nan))
                rows.append({"object": name, "gripper": gripper, "seed": seed, "opening_m": conversion.grasp.opening,
                             "outcome": record.outcome.value, "close_pads_N": close[0], "close_links_N": close[1],
                             "lift_pads_N": lift[0], "lift_links_N": lift[1]})
                tried += 1
                if tried >= per_seed:
                    break
    return pd.DataFrame(rows)


def summary(frame: pd.DataFrame) -> pd.DataFrame:
    bins = pd.cut(frame["opening_m"], OPENING_BINS_M)
    return frame.groupby([frame["object"], frame["gripper"], bins], observed=True).agg(
        attempts=("outcome", "size"), success=("outcome", lambda o: (o == "success").mean()),
        close_pads_N=("close_pads_N", "median"), close_links_N=("close_links_N", "median"),
        lift_pads_N=("lift_pads_N", "median")).round(3).reset_index()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", nargs="+", required=True, help="object names, or all (every object of --set)")
    parser.add_argument("--set", default="train")
    parser.add_argument("--gripper", nargs="+", default=["parallel", "three-finger"])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    names = [o.name for o in assets.load_object_set(args.set).objects] if args.object == ["all"] else args.object
    frame = pd.concat([probe(name, args.set, gripper, args.seeds) for name in names for gripper in args.gripper])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    frame.to_csv(args.out, index=False)
    table = summary(frame)
    table.to_csv(args.out.with_name(args.out.stem + "_summary.csv"), index=False)
    print(table.to_string(index=False))


if __name__ == "__main__":
    main()
