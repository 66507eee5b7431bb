"""Training the three networks on the harness's own labelled scenes.

The recipe follows the papers (losses, Adam with step decay, batch 8, the augmentations of
AFFGA-Net's code) at a size a CPU trains in minutes: the compact backbone, training crops
smaller than the inference crop (the networks are fully convolutional) and few epochs. Each
epoch ends with a checkpoint (``--resume`` continues from it), the image metric on every held-out
scene, a physics check of trials on training objects (:mod:`harness.learning.selection`) and a
training-curve PNG; the epoch the physics check rates best (or, with ``select_by="image"``, the image
metric) is saved as a policy checkpoint with its card (see :mod:`policies.learned`). Every epoch's
weights and card also stay in ``epochs/``: a check of 50-80 steps picks among noisy figures, so with
``recheck_top`` the check's best few epochs run again on fresh trials once the last epoch is done, and
the best of them there is kept (:class:`harness.learning.selection.Recheck`).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import cast

import numpy as np

from harness.contract import ANGLE_BINS, HarnessError
from harness.files import atomic_write
from harness.learning.labelling import GraspLabels, bin_centres
from harness.learning.selection import PhysicsCheck, Recheck, physics_check, recheck
from harness.trials.results import git_commit
from policies.learned import AFFGAPolicy, RectanglePolicy, TrianglePolicy

WIDTH_SCALE = {policy.kind: policy.width_scale for policy in (AFFGAPolicy, TrianglePolicy, RectanglePolicy)}
"""Pixels that a width output of 1 means: each policy's own scale, so training and inference agree."""
CHECK_GRIPPER = {policy.kind: policy.plans_for or "three-finger" for policy in (AFFGAPolicy, TrianglePolicy,
                                                                                 RectanglePolicy)}
"""The hand each network's physics check runs with: the one it plans for, else paper A's three fingers."""


@dataclass(frozen=True)
class Recipe:
    """Everything that decides what a training run produces (written into the weights' card)."""

    network: str
    backbone: str = "resnet18"
    channels: int = 64
    epochs: int = 6
    batch_size: int = 8
    learning_rate: float = 1e-3
    lr_halvings: int = 4
    """The learning rate halves this many times, evenly spread (paper A: at 100/200/300/400 of 500 epochs)."""
    crop: int = 224
    """Training crop; inference uses the policy's own (320 for RGB, 300 for depth)."""
    crop_jitter_px: int = 30
    rotation_deg: float = 30.0
    scale_range: tuple[float, float] = (0.9, 1.1)
    flip: bool = True
    colour_jitter: float = 0.1
    loss_weights: tuple[float, float, float] = (1.0, 10.0, 5.0)
    """affga: confidence, angle, width (paper A's weights; the released code uses 1, 10, 1)."""
    confidence_pos_weight: float = 4.0
    """Weight of labelled pixels in the confidence (quality) loss. The papers use 1; after the few
    epochs a CPU affords, plain losses leave the region peaks below the protocols' 0.5 threshold
    (labelled pixels are about 2 % of a crop), so the compact recipe weighs them 4x."""
    angle_spread_deg: float = 0.0
    """Each admissible angle bin's neighbours within this many degrees are admissible in the angle loss's
    target too (the papers: 0, one 3-degree bin per arrow). With one bin in 120 positive and a few CPU
    epochs the angle head learns only the base rate (sigmoid 0.02 at every bin of the pixels it is read
    at), so its argmax is no better than a random angle. A wider target was meant to give it a gradient
    toward the right side of the circle; at 15 degrees and five epochs it learnt no more (measured in
    results/reference/angles/). The image metric reads the labels as they are."""
    angle_loss: str = "bce"
    """``bce``: the papers' multi-label sigmoid cross-entropy, bin by bin. ``softmax``: cross-entropy of a
    softmax over the bins against the label's admissible bins, each an equal share: only the bins' order
    is trained, which is all the read-out's argmax uses, and no guess of the bins' base rate lowers it
    (two pilot epochs still read ln K: results/reference/angles/). The policy reads the best bin either
    way; ``angles`` above 1 reads the others' sigmoids and assumes bce."""
    masked_geometry_loss: bool = True
    """Angle and width losses only where there is a label. The papers take them over every pixel
    (labels are 0 elsewhere); with labels on about 2 % of the pixels and a few CPU epochs that leaves
    the angle and width heads near 0 at the grasps, so the compact recipe masks them."""
    precision: str = "auto"
    """``bf16`` autocast, ``fp32``, or ``auto``: bf16 on CUDA and on CPUs with bf16 matrix units (measured
    1.7x faster per training step here), fp32 elsewhere."""
    seed: int = 0
    max_scenes: int | None = None
    threads: int | None = None
    select_by: str = "physics"
    """Which epoch is kept: the best headline rate of the physics check (``physics``) or the best image
    metric (``image``, the first shipped weights' rule)."""
    physics_steps: int = 40
    """Steps per protocol of the physics check."""
    recheck_top: int = 0
    """How many of the physics check's best epochs run again on the recheck's trials (0: none)."""
    recheck_seeds: int = 2
    recheck_steps: int = 150
    """Steps per protocol and seed of the recheck."""

    def __post_init__(self) -> None:
        if self.network not in WIDTH_SCALE:
            raise HarnessError(f"unknown network {self.network!r}; available: {', '.join(WIDTH_SCALE)}")
        if self.lr_halvings < 0:
            raise HarnessError(f"--lr-halvings must be at least 0, got {self.lr_halvings}")
        if self.select_by not in ("physics", "image"):
            raise HarnessError(f"--select-by must be physics or image, got {self.select_by!r}")
        if not 0 <= self.angle_spread_deg < 180:
            raise HarnessError(f"--angle-spread must be at least 0 and under 180 degrees, got {self.angle_spread_deg}")
        if self.angle_loss not in ("bce", "softmax"):
            raise HarnessError(f"--angle-loss must be bce or softmax, got {self.angle_loss!r}")
        if self.recheck_top < 0:
            raise HarnessError(f"--recheck-top must be at least 0, got {self.recheck_top}")
        for name in ("epochs", "batch_size", "crop", "physics_steps", "recheck_seeds", "recheck_steps"):
            if getattr(self, name) < 1:
                raise HarnessError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")

    @property
    def physics_check(self) -> PhysicsCheck:
        return PhysicsCheck(steps=self.physics_steps)

    @property
    def recheck(self) -> Recheck:
        return Recheck(self.recheck_top, self.recheck_seeds, self.recheck_steps)

    @property
    def inputs(self) -> str:
        return "depth" if self.network == "rectangle" else "rgb"

    @property
    def inference_crop(self) -> int:
        return 300 if self.network == "rectangle" else 320


# ---------------------------------------------------------------- augmentation (pure numpy)


@dataclass(frozen=True)
class Warp:
    """Output crop pixel -> source pixel: a rotation (counter-clockwise as shown), a scale, an
    optional horizontal mirror, about a source centre."""

    centre: tuple[float, float]
    size: int
    rotation: float = 0.0
    scale: float = 1.0
    flip: bool = False

    def source_coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """(u, v) source coordinates of every output pixel, each (size, size)."""
        v, u = np.mgrid[0:self.size, 0:self.size].astype(np.float64)
        x, y = (u - (self.size - 1) / 2) / self.scale, (v - (self.size - 1) / 2) / self.scale
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        # inverse of the pixel-space rotation [[c, s], [-s, c]] is [[c, -s], [s, c]]
        x, y = c * x - s * y, s * x + c * y
        if self.flip:
            x = -x
        return x + self.centre[0], y + self.centre[1]

    def angle(self, theta):
        """Where an image angle goes."""
        return ((math.pi - theta) if self.flip else theta) + self.rotation

    def bin_permutation(self, bins: int = ANGLE_BINS) -> np.ndarray:
        """new_bins[:, perm[k]] = old_bins[:, k]."""
        return (np.floor(self.angle(bin_centres(bins)) % (2 * math.pi) / (2 * math.pi) * bins).astype(int)) % bins


def warp_image(image: np.ndarray, warp: Warp, order: int = 1) -> np.ndarray:
    from scipy import ndimage

    u, v = warp.source_coordinates()
    if image.ndim == 2:
        return ndimage.map_coordinates(image, [v, u], order=order, mode="nearest")
    return np.stack([ndimage.map_coordinates(image[..., c], [v, u], order=order, mode="nearest")
                     for c in range(image.shape[-1])], axis=-1)


@dataclass
class Targets:
    """Dense training maps of one crop."""

    confidence: np.ndarray
    """(S, S) float32, 1 in the grasp regions."""
    angles: np.ndarray
    """(K, S, S) bool."""
    width_px: np.ndarray
    theta: np.ndarray
    """(S, S) the labels' first angle (for rectangle targets)."""


def warp_labels(labels: GraspLabels, shape: tuple[int, int], warp: Warp) -> Targets:
    """The labels seen through a warp: nearest source label per output pixel, angles moved, widths scaled."""
    u, v = warp.source_coordinates()
    iu, iv = np.round(u).astype(int), np.round(v).astype(int)
    inside = (iu >= 0) & (iu < shape[1]) & (iv >= 0) & (iv < shape[0])
    index = np.full(u.shape, -1, np.int64)
    index[inside] = labels.index_map(shape)[iv[inside], iu[inside]]
    labelled = index >= 0
    angles = np.zeros((labels.angles.shape[1], *u.shape), bool)
    if labelled.any():
        moved = np.zeros_like(labels.angles)
        moved[:, warp.bin_permutation(labels.angles.shape[1])] = labels.angles
        angles[:, labelled] = moved[index[labelled]].T
    width = np.zeros(u.shape, np.float32)
    width[labelled] = labels.width_px[index[labelled]] * warp.scale
    theta = np.zeros(u.shape, np.float32)
    theta[labelled] = warp.angle(labels.theta[index[labelled]])
    return Targets(labelled.astype(np.float32), angles, width, theta)


def spread_bins(angles: np.ndarray, half_width: int) -> np.ndarray:
    """(N, K) admissible bins -> the same with every bin within ``half_width`` of an admissible one (around
    the circle) admissible too."""
    spread = angles.copy()
    for shift in range(1, half_width + 1):
        spread |= np.roll(angles, shift, axis=1) | np.roll(angles, -shift, axis=1)
    return spread


def random_warp(recipe: Recipe, image_shape: tuple[int, int], rng: np.random.Generator, train: bool) -> Warp:
    """A training warp, or the policy's centred crop for validation."""
    centre = ((image_shape[1] - 1) / 2, (image_shape[0] - 1) / 2)
    if not train:
        return Warp(centre, recipe.inference_crop)
    # Training crops smaller than the inference crop roam over the whole inference field.
    reach = recipe.crop_jitter_px + max(0, recipe.inference_crop - recipe.crop) / 2
    offset = rng.uniform(-reach, reach, 2)
    return Warp((centre[0] + offset[0], centre[1] + offset[1]), recipe.crop,
                rotation=math.radians(rng.uniform(-recipe.rotation_deg, recipe.rotation_deg)),
                scale=float(rng.uniform(*recipe.scale_range)), flip=bool(recipe.flip and rng.random() < 0.5))


# ---------------------------------------------------------------- data


class SceneCrops:
    """Dataset scenes -> (input, target maps) crops; a torch map-style dataset."""

    def __init__(self, files: list[Path], recipe: Recipe, train: bool) -> None:
        self.files, self.recipe, self.train = list(files), recipe, train
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, item: int):
        import torch

        from harness.learning.dataset import load_sample
        from policies.learned import depth_input, rgb_input

        sample = load_sample(self.files[item])
        rng = np.random.default_rng([self.recipe.seed, self.epoch, item, int(self.train)])
        warp = random_warp(self.recipe, sample.observation.depth.shape, rng, self.train)
        labels = sample.labels
        if self.recipe.angle_spread_deg > 0:
            half_width = round(self.recipe.angle_spread_deg / (360.0 / labels.angles.shape[1]))
            labels = replace(labels, angles=spread_bins(labels.angles, half_width))
        targets = warp_labels(labels, sample.observation.depth.shape, warp)
        if self.recipe.inputs == "depth":
            network_input = depth_input(warp_image(sample.observation.depth, warp))
        else:
            rgb = warp_image(sample.observation.rgb, warp).astype(np.float32)
            if self.train and self.recipe.colour_jitter:
                gain, bias = rng.uniform(1 - self.recipe.colour_jitter, 1 + self.recipe.colour_jitter, 2)
                rgb = np.clip(rgb * gain + (bias - 1) * 128, 0, 255)
            network_input = rgb_input(rgb.astype(np.uint8))
        scale = WIDTH_SCALE[self.recipe.network]
        target = {"confidence": torch.from_numpy(targets.confidence[None]),
                  "width": torch.from_numpy(np.clip(targets.width_px / scale, 0, 1)[None])}
        if self.recipe.network == "rectangle":
            target["cos2"] = torch.from_numpy((np.cos(2 * targets.theta) * targets.confidence)[None])
            target["sin2"] = torch.from_numpy((np.sin(2 * targets.theta) * targets.confidence)[None])
        else:
            target["angles"] = torch.from_numpy(targets.angles)  # bool; made float per batch
        return torch.from_numpy(np.ascontiguousarray(network_input)), target


# ---------------------------------------------------------------- losses


def loss_terms(network: str, outputs, target, recipe: Recipe) -> dict:
    """Each paper's loss, term by term (the total is their sum)."""
    import torch
    import torch.nn.functional as F

    labelled = target["confidence"]
    if recipe.masked_geometry_loss:
        count = labelled.sum().clamp_min(1.0)

        def geometry(values):  # per-pixel losses (N, C, H, W) -> mean over labelled pixels and channels
            return (values * labelled).sum() / (count * values.shape[1])
    else:
        def geometry(values):
            return values.mean()

    def angle_term(angles):
        admissible = target["angles"].float()
        if recipe.angle_loss == "bce":
            return geometry(F.binary_cross_entropy_with_logits(angles, admissible, reduction="none"))
        shares = admissible / admissible.sum(1, keepdim=True).clamp_min(1.0)
        return geometry(-(shares * F.log_softmax(angles.float(), dim=1)).sum(1, keepdim=True))

    if network == "affga":
        confidence, angles, width = outputs
        a, b, c = recipe.loss_weights
        pos = torch.tensor(recipe.confidence_pos_weight, device=confidence.device)
        return {"confidence": a * F.binary_cross_entropy_with_logits(confidence, labelled, pos_weight=pos),
                "angle": b * angle_term(angles),
                "width": c * geometry(F.binary_cross_entropy_with_logits(width, target["width"], reduction="none"))}
    if network == "triangle":
        confidence, angles, width = outputs
        weight = torch.tensor([1.0, recipe.confidence_pos_weight], device=confidence.device)
        return {"confidence": F.cross_entropy(confidence, labelled[:, 0].long(), weight=weight),
                "angle": angle_term(angles),
                "width": geometry((width - target["width"]) ** 2)}
    quality, cos2, sin2, width = outputs
    weight = 1 + (recipe.confidence_pos_weight - 1) * labelled
    return {"quality": (weight * (quality - labelled) ** 2).mean(), "cos2": geometry((cos2 - target["cos2"]) ** 2),
            "sin2": geometry((sin2 - target["sin2"]) ** 2), "width": geometry((width - target["width"]) ** 2)}


# ---------------------------------------------------------------- the loop


@dataclass
class History:
    epochs: list[dict] = field(default_factory=list)
    select_by: str = "physics"

    @property
    def best(self) -> dict | None:
        """The epoch the check keeps; ties go to the lower held-out loss."""
        return next(iter(self.ranked()), None)

    def ranked(self) -> list[dict]:
        """The epochs, the check's best first."""
        if self.select_by == "physics":
            return sorted(self.epochs, key=lambda e: (-e["physics"]["headline"], e["val_loss"]))
        return sorted(self.epochs, key=lambda e: (-e["val_metric"], e["val_loss"]))


def _card(recipe: Recipe, data: Path, manifest: dict, history: History, epoch: dict, command: str,
          train_scenes: int, val_scenes: int) -> dict:
    return {"network": recipe.network, "recipe": asdict(recipe), "training_command": command,
            "git_commit": git_commit(),
            "data": str(data), "data_command": manifest.get("command", ""), "data_spec": manifest.get("spec", {}),
            "train_scenes": train_scenes, "val_scenes": val_scenes, "epoch": epoch["epoch"],
            "selected_by": (recipe.physics_check.describe() if recipe.select_by == "physics"
                            else "the image metric"),
            "physics": epoch.get("physics"),
            "val_metric": epoch["val_metric"],
            "val_metric_name": "top-1 grasp correct (Cornell-style: angle <= 30 deg, "
                               "Jaccard >= 0.25) on every held-out scene",
            "history": history.epochs}


def train(recipe: Recipe, data: Path, out: Path, resume: bool = False, command: str = "",
          progress: bool = True, workers: int = 1) -> dict:
    """Train, validate every epoch, keep the best (rechecked on ``workers`` processes where the recipe
    says so); return the card of the kept epoch."""
    import torch
    from torch.utils.data import DataLoader, Dataset

    from harness.learning.dataset import check_training_data, scene_files, stored_jaws
    from harness.progress import progress_bar
    from policies.learned import build_network

    manifest = check_training_data(Path(data))
    out = Path(out)
    state_path = out / "checkpoint.pt"
    if state_path.exists() and not resume:
        raise HarnessError(f"{out} already holds a training run; pass --resume to continue it or choose another --out")
    if resume and not state_path.exists():
        raise HarnessError(f"nothing to resume in {out} (no checkpoint.pt)")
    out.mkdir(parents=True, exist_ok=True)
    if recipe.threads:
        torch.set_num_threads(recipe.threads)
    torch.manual_seed(recipe.seed)
    train_files, val_files = scene_files(data, "train"), scene_files(data, "val")
    if recipe.max_scenes:
        train_files = train_files[:recipe.max_scenes]
        val_files = val_files[:max(1, recipe.max_scenes // 9)]
    if not train_files or not val_files:
        raise HarnessError(f"{data} needs training and held-out scenes (every 10th is held out); it has "
                           f"{len(train_files)} and {len(val_files)}")
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    from policies.learned import resolve_precision

    precision = resolve_precision(recipe.precision, device.type)
    options = {} if recipe.network == "rectangle" else {"channels": recipe.channels}
    network = build_network(recipe.network, recipe.backbone, **options).to(device, memory_format=torch.channels_last)
    set_output_priors(network, recipe.network)
    optimiser = torch.optim.Adam(network.parameters(), lr=recipe.learning_rate)
    step_epochs = max(1, recipe.epochs // (recipe.lr_halvings + 1))
    scheduler = torch.optim.lr_scheduler.MultiStepLR(
        optimiser, [step_epochs * k for k in range(1, recipe.lr_halvings + 1)], gamma=0.5)
    history, start = History(select_by=recipe.select_by), 0
    if resume:
        state = torch.load(state_path, map_location=device, weights_only=False)
        # Only the number of epochs (to train a run longer) and the recheck after the last may change.
        changed = {k: (state["recipe"].get(k), v) for k, v in asdict(recipe).items()
                   if k not in AFTER_TRAINING and state["recipe"].get(k) != v}
        if changed:
            raise HarnessError(f"--resume with another recipe than the run in {out}: {changed}")
        network.load_state_dict(state["network"])
        optimiser.load_state_dict(state["optimiser"])
        scheduler.load_state_dict(state["scheduler"])
        history, start = History(state["history"], recipe.select_by), state["epoch"] + 1
        torch.set_rng_state(state["torch_rng"])
    crops = SceneCrops(train_files, recipe, train=True)
    # SceneCrops is a map-style dataset (__len__, __getitem__) without subclassing torch's Dataset.
    loader: DataLoader = DataLoader(cast(Dataset, crops), batch_size=recipe.batch_size, shuffle=True, num_workers=0,
                                    drop_last=True, generator=torch.Generator().manual_seed(recipe.seed))
    jaws = stored_jaws(data)

    def card_of(epoch: dict) -> dict:
        return _card(recipe, Path(data), manifest, history, epoch, command, len(train_files), len(val_files))

    for epoch in range(start, recipe.epochs):
        crops.epoch = epoch
        network.train()
        totals: dict[str, float] = {}
        began, batches = time.perf_counter(), 0
        bar = progress_bar(loader, desc=f"{recipe.network} epoch {epoch + 1}/{recipe.epochs}", unit="batch",
                   disable=not progress)
        for inputs, target in bar:
            inputs = inputs.to(device, memory_format=torch.channels_last)
            target = {k: v.to(device) for k, v in target.items()}
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16"):
                terms = loss_terms(recipe.network, network(inputs), target, recipe)
            loss = sum(terms.values())
            if not torch.isfinite(loss):
                raise HarnessError(f"training diverged at epoch {epoch + 1} (loss {loss.item()}); lower --lr")
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            batches += 1
            for name, value in terms.items():
                totals[name] = totals.get(name, 0.0) + value.item()
            bar.set_postfix(loss=f"{loss.item():.4f}")
        scheduler.step()
        network.eval()
        seconds = time.perf_counter() - began
        metric, val_loss = validate(network, recipe, val_files, jaws, device)
        record = {"epoch": epoch + 1, "train_loss": sum(totals.values()) / max(1, batches),
                  "train_terms": {k: v / max(1, batches) for k, v in totals.items()}, "val_loss": val_loss,
                  "val_metric": metric, "lr": optimiser.param_groups[0]["lr"], "seconds": seconds,
                  "precision": precision, "git_commit": git_commit()}  # a resumed run: which code trained each epoch
        if recipe.select_by == "physics":
            record["physics"] = physics_check(recipe.network, network, device, CHECK_GRIPPER[recipe.network],
                                              out / "physics" / f"epoch-{epoch + 1}",
                                              recipe.physics_check)
        history.epochs.append(record)
        if progress:
            physics = (f", physics check {100 * record['physics']['headline']:.1f} % of "
                       f"{record['physics']['steps']} steps" if "physics" in record else "")
            print(f"epoch {epoch + 1}: train loss {record['train_loss']:.4f}, val loss {val_loss:.4f}, "
                  f"val top-1 correct {100 * metric:.1f} %{physics} ({seconds:.0f} s)", flush=True)
        card = card_of(record)
        # Every epoch's weights stay, so that the best few can be checked again on more trials than the check's.
        save_policy_checkpoint(network, recipe, card, out / "epochs" / f"{recipe.network}-epoch-{epoch + 1}.pt")
        if history.best is record:
            save_policy_checkpoint(network, recipe, card, out / f"{recipe.network}.pt")
        state = {"recipe": asdict(recipe), "network": network.state_dict(), "optimiser": optimiser.state_dict(),
                 "scheduler": scheduler.state_dict(), "history": history.epochs, "epoch": epoch,
                 "torch_rng": torch.get_rng_state()}
        atomic_write(state_path, partial(torch.save, state))
        plot_history(history, out / "training_curve.png", recipe.network)
    best = history.best
    assert best is not None  # Recipe requires epochs >= 1, so an epoch is recorded
    card = _rechecked(recipe, out, history, workers, progress, card_of) if recipe.recheck_top else card_of(best)
    atomic_write(out / "card.json", json.dumps(card, indent=2))
    return card


AFTER_TRAINING = ("epochs", "recheck_top", "recheck_seeds", "recheck_steps")
"""The recipe's fields that a resumed run may change: they train it longer or choose among its epochs."""


def _rechecked(recipe: Recipe, out: Path, history: History, workers: int, progress: bool, card_of) -> dict:
    """Run the check's best epochs again (:class:`Recheck`), ship the best of them as ``NET.pt`` with the
    recheck's figures on its card, and return that card."""
    check = recipe.recheck
    candidates = history.ranked()[:check.top]
    weights = {e["epoch"]: out / "epochs" / f"{recipe.network}-epoch-{e['epoch']}.pt" for e in candidates}
    if missing := [str(path) for path in weights.values() if not path.is_file()]:
        raise HarnessError(f"the recheck runs the weights each epoch left in {out / 'epochs'}; missing: "
                           f"{', '.join(missing)}")
    figures = recheck(recipe.network, CHECK_GRIPPER[recipe.network], weights, out / "recheck", check, workers,
                      progress)
    # The recheck's best; a tie goes to the epoch the check rated higher.
    kept = max(range(len(candidates)), key=lambda i: (figures[candidates[i]["epoch"]]["headline"], -i))
    card = card_of(candidates[kept])
    card["selected_by"] += "; " + check.describe()
    card["recheck"] = {"check": asdict(check), "by_epoch": {str(epoch): f for epoch, f in figures.items()},
                       "chosen": candidates[kept]["epoch"], "git_commit": git_commit()}
    card = json.loads(json.dumps(card))  # as the files will hold it
    _with_card(weights[candidates[kept]["epoch"]], out / f"{recipe.network}.pt", card)
    return card


def validate(network, recipe, files, jaws, device, limit: int | None = None) -> tuple[float, float]:
    """Top-1 correct fraction and mean loss over the held-out scenes (the first ``limit`` of them)."""
    import torch

    from harness.learning.dataset import load_sample
    from harness.learning.metrics import grasp_correct
    from policies.learned import policy_for_network

    files = list(files)[:limit]
    policy = policy_for_network(recipe.network, network, device)
    crops = SceneCrops(files, recipe, train=False)
    correct, losses = 0, []
    with torch.no_grad():
        for item, path in enumerate(files):
            inputs, target = crops[item]
            outputs = network(inputs[None].to(device, memory_format=torch.channels_last))
            terms = loss_terms(recipe.network, outputs, {k: v[None].to(device) for k, v in target.items()}, recipe)
            losses.append(float(sum(terms.values())))
            sample = load_sample(path)
            candidates = policy.plan(sample.observation, jaws)
            if candidates:
                top = max(candidates, key=lambda c: c.confidence)
                correct += grasp_correct(top, sample.labels, symmetric=recipe.network == "rectangle")
    return correct / max(1, len(files)), float(np.mean(losses)) if losses else math.nan


def set_output_priors(network, kind: str, confidence: float = 0.02, angle: float = 2 / ANGLE_BINS,
                      width: float = 0.35) -> None:
    """Start each sigmoid head's bias at its label prior (as RetinaNet does for rare positives).

    From the default bias of 0, AFFGA-Net's confidence head (ReLU, then a 1x1 convolution) learned in
    its first epoch to mark grasps by the *absence* of features, behind negative weights: its output
    then cannot rise above sigmoid(bias), and stayed at 0.43, under the 0.5 threshold (measured). From
    the prior, background is the bias's job and grasps are what features add."""
    import torch

    def logit(p: float) -> float:
        return math.log(p / (1 - p))

    if kind == "affga":
        layers = {"confidence": network.confidence_head[-1], "angle": network.angle_head[-1],
                  "width": network.width_head[-1]}
    elif kind == "triangle":
        layers = {"confidence": network.confidence, "angle": network.angle, "width": network.width}
    else:
        return
    with torch.no_grad():
        if kind == "triangle":
            layers["confidence"].bias.copy_(torch.tensor([0.0, logit(confidence)]))
            layers["width"].bias.fill_(width)
        else:
            layers["confidence"].bias.fill_(logit(confidence))
            layers["width"].bias.fill_(logit(width))
        layers["angle"].bias.fill_(logit(angle))


def save_policy_checkpoint(network, recipe: Recipe, card: dict, path: Path) -> None:
    """The checkpoint format :func:`policies.learned.load_checkpoint` reads, packed to ship small."""
    from policies.learned import pack_state_dict

    options = {} if recipe.network == "rectangle" else {"channels": recipe.channels}
    state = pack_state_dict(network.state_dict())
    _write_checkpoint({"network": recipe.network, "backbone": recipe.backbone, "options": options,
                       "state_dict": state, "card": card}, path)


def _with_card(source: Path, path: Path, card: dict) -> None:
    """A copy of a policy checkpoint with another card: the same tensors, shipped under ``path``."""
    import torch

    _write_checkpoint({**torch.load(source, map_location="cpu", weights_only=False), "card": card}, path)


def _write_checkpoint(checkpoint: dict, path: Path) -> None:
    import torch

    atomic_write(path, partial(torch.save, checkpoint))
    atomic_write(Path(path).with_suffix(".card.json"), json.dumps(checkpoint["card"], indent=2))


def plot_history(history: History, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [e["epoch"] for e in history.epochs]
    figure, (left, right) = plt.subplots(1, 2, figsize=(9, 3.5))
    left.plot(epochs, [e["train_loss"] for e in history.epochs], "o-", label="train")
    left.plot(epochs, [e["val_loss"] for e in history.epochs], "s-", label="held-out")
    left.set_xlabel("epoch"), left.set_ylabel("loss"), left.legend()
    right.plot(epochs, [100 * e["val_metric"] for e in history.epochs], "o-", color="tab:green",
               label="held-out top-1 correct")
    if all("physics" in e for e in history.epochs):
        right.plot(epochs, [100 * e["physics"]["headline"] for e in history.epochs], "s-", color="tab:purple",
                   label="physics check")
    right.set_xlabel("epoch"), right.set_ylabel("%"), right.set_ylim(0, 100), right.legend()
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)

