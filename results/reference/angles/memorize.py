"""Can the compact AFFGA-Net's angle head fit one held-out scene's angles?

    python results/reference/angles/memorize.py bce|softmax [augment]

Fits the network (CPU, one thread, seed 0) to scene 3 of data/train-ep15's held-out scenes with Adam at
1e-3, printing the loss terms; then reads its best angle bin at every labelled pixel of the scene's
centred crop. ``augment`` draws a new training warp each step (300 steps), as training does; without it
every step sees the centred crop (150 steps).
"""
import sys

import torch

sys.path.insert(0, ".")
from harness.learning.dataset import scene_files
from harness.learning.training import Recipe, SceneCrops, loss_terms
from policies.learned import build_network

torch.manual_seed(0)
torch.set_num_threads(1)
kind, augment = sys.argv[1], sys.argv[2:] == ["augment"]
recipe = Recipe("affga", angle_loss=kind, loss_weights=(1.0, 1.0, 1.0)) if kind == "softmax" else Recipe("affga")
files = scene_files("data/train-ep15", "val")[3:4]
crops, centred = SceneCrops(files, recipe, train=augment), SceneCrops(files, recipe, train=False)


def batch(dataset: SceneCrops):
    x, target = dataset[0]
    return x[None], {k: v[None] for k, v in target.items()}


net = build_network("affga", backbone="resnet18", channels=64)
net.train()
optimiser = torch.optim.Adam(net.parameters(), 1e-3)
steps = 301 if augment else 151
for step in range(steps):
    crops.epoch = step
    x, target = batch(crops)
    terms = loss_terms("affga", net(x), target, recipe)
    loss = sum(terms.values())
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()
    if step % (steps // 6) == 0:
        print(step, {k: round(float(v), 4) for k, v in terms.items()}, flush=True)
net.eval()
x, target = batch(centred)
with torch.no_grad():
    angles = net(x)[1][0]
labelled = target["confidence"][0, 0] > 0
best = angles[:, labelled].argmax(0)
right = target["angles"][0][:, labelled][best, torch.arange(len(best))].float().mean()
print(f"centred crop: the best bin is admissible at {float(right):.3f} of {int(labelled.sum())} labelled pixels")
