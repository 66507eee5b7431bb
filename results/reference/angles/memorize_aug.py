"""Can AFFGA-Net's angle head memorise one held-out scene's angles (no augmentation)? 150 Adam steps."""
import sys; sys.path.insert(0, ".")
import torch
from harness.learning.dataset import scene_files
from harness.learning.training import Recipe, SceneCrops, loss_terms
from policies.learned import build_network
torch.manual_seed(0); torch.set_num_threads(1)
kind = sys.argv[1]
recipe = Recipe("affga", angle_loss=kind, loss_weights=(1.0, 1.0, 1.0)) if kind == "softmax" else Recipe("affga")
crops = SceneCrops(scene_files("data/train-ep15", "val")[3:4], recipe, train=True)
import numpy as np

net = build_network("affga", backbone="resnet18", channels=64); net.train()
opt = torch.optim.Adam(net.parameters(), 1e-3)
for step in range(301):
    crops.epoch = step; x, target = crops[0]; x = x[None]; target = {k: v[None] for k, v in target.items()}
    terms = loss_terms("affga", net(x), target, recipe)
    loss = sum(terms.values()); opt.zero_grad(); loss.backward(); opt.step()
    if step % 50 == 0:
        print(step, {k: round(float(v), 4) for k, v in terms.items()}, flush=True)
net.eval()
with torch.no_grad():
    conf, ang, wid = net(x)
lab = target["confidence"][0, 0] > 0
best = ang[0][:, lab].argmax(0)
adm = target["angles"][0][:, lab]
print("memorised: best bin admissible at", float(adm[best, torch.arange(len(best))].float().mean()), "of", int(lab.sum()), "pixels")
crops2 = SceneCrops(crops.files, recipe, train=False)
x, target = crops2[0]; x = x[None]; target = {k: v[None] for k, v in target.items()}
with torch.no_grad():
    conf, ang, wid = net(x)
lab = target["confidence"][0, 0] > 0
best = ang[0][:, lab].argmax(0)
adm = target["angles"][0][:, lab]
print("centred crop after augmented training: best bin admissible at", float(adm[best, torch.arange(len(best))].float().mean()))
