"""How often a network's best angle bin is an admissible one, at every labelled pixel of the held-out scenes.

The image metric (top-1 grasp correct) reads one grasp a scene; this reads the angle head alone, where the
labels say what the angle may be. A pixel counts as right where the best bin lies within ``--tolerance``
degrees of one of its label's admissible bins. Any-angle labels (round parts) are left out: every bin is
right there. "chance" is what a uniformly random bin scores against the same labels.

    python bench/angle_accuracy.py --data data/train-ep15 [--policy affga] [--weights W] \\
        [--tolerance 15 30] [--out table.csv]
"""

from __future__ import annotations

import own_checkout  # noqa: F401  (first: this checkout's harness)

import argparse
from pathlib import Path

import numpy as np
import pandas as pd


def circular_gap(bins: int) -> np.ndarray:
    """(bins, bins) distance in bins around the circle."""
    index = np.arange(bins)
    gap = np.abs(index[:, None] - index[None])
    return np.minimum(gap, bins - gap)


def angle_accuracy(policy_name: str, weights: str | None, data: Path, tolerances: list[float]) -> pd.DataFrame:
    from harness.learning.dataset import load_sample, scene_files
    from harness.learning.labelling import ANY, KIND_NAMES
    from policies.learned import _NetworkPolicy
    from policies.registry import make_policy

    policy = make_policy(policy_name, **({"weights": weights} if weights else {}))
    if not isinstance(policy, _NetworkPolicy):
        raise SystemExit(f"{policy_name} is not one of the harness's networks")
    files = scene_files(data, "val")
    if not files:
        raise SystemExit(f"no held-out scenes under {data}")
    counts: dict[tuple[str, float, str], list[float]] = {}
    for path in files:
        sample = load_sample(path)
        labels = sample.labels
        _, angles, *_, top, left, _ = policy._maps(sample.observation)
        rows, cols = labels.rows.astype(int) - top, labels.cols.astype(int) - left
        size = angles.shape[1]
        keep = (rows >= 0) & (rows < size) & (cols >= 0) & (cols < size) & (labels.kind != ANY)
        if not keep.any():
            continue
        bins = angles.shape[0]
        best = np.argmax(angles[:, rows[keep], cols[keep]], axis=0)
        admissible = labels.angles[keep]
        gap = circular_gap(bins)
        for tolerance in tolerances:
            within = gap <= round(tolerance / (360.0 / bins))  # (bins, bins): bin a within tolerance of bin b
            near = (admissible.astype(np.int32) @ within.astype(np.int32)) > 0  # (N, bins): bins near a label's
            right = near[np.arange(len(best)), best]
            chance = near.mean(axis=1)
            for kind in np.unique(labels.kind[keep]):
                of_kind = labels.kind[keep] == kind
                for reader, scores in (("network", right), ("chance", chance)):
                    entry = counts.setdefault((KIND_NAMES[int(kind)], tolerance, reader), [0.0, 0.0])
                    entry[0] += float(scores[of_kind].sum())
                    entry[1] += float(of_kind.sum())
    rows_out = []
    for (kind, tolerance, who), (right_sum, pixels) in sorted(counts.items()):
        rows_out.append({"label": kind, "tolerance_deg": tolerance, "reader": who, "pixels": int(pixels),
                         "right_pct": round(100 * right_sum / pixels, 1)})
    table = pd.DataFrame(rows_out)
    return (table.pivot_table(index=["label", "tolerance_deg", "pixels"], columns="reader", values="right_pct")
            .reset_index())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--policy", default="affga", choices=["affga", "triangle"])
    parser.add_argument("--weights", default=None)
    parser.add_argument("--tolerance", type=float, nargs="+", default=[15.0, 30.0])
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    table = angle_accuracy(args.policy, args.weights, args.data, args.tolerance)
    print(f"{args.policy} ({args.weights or 'shipped weights'}) on the held-out scenes of {args.data}")
    print(table.to_string(index=False))
    if args.out is not None:
        table.to_csv(args.out, index=False)


if __name__ == "__main__":
    main()
