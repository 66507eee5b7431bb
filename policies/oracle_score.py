"""How likely an oracle candidate is to succeed: a small network over its ground-truth terms, fitted to
rehearsals.

The oracle's geometric cost ranks candidates by rules of thumb (near the centre of mass, room for
both jaws, objects on top first). Which of its first candidates physics then carries to the
receptacle depends on more than each rule alone: a small light object is pushed where a heavy one
is held, a grasp along a long object's axis slips where one across it holds. This network is
fitted to what rehearsals in physics said of the oracle's candidates (``bench/oracle_study.py``,
on seeds no table uses) and re-orders the oracle's first candidates by it. Pure numpy, so the
oracle stays cheap and free of MuJoCo and torch.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FEATURES = ("offset_m", "width_m", "margin_m", "margin_d1_m", "margin_d2_m", "level", "wider", "chord_m",
            "below_top_m", "top_m", "support_m", "area_m2", "point_below_top_m", "closing_along_major", "elongation",
            "descent_m")
"""The terms the network reads: those of :class:`policies.oracle.Candidates`, and ``descent_m``, how far
below its grasp point's surface the harness's conversion brings the candidate's TCP (the truth's
``descent``): a grasp that cannot come down pinches only the object's top."""
DEFAULT_PATH = Path(__file__).resolve().parent / "weights" / "oracle_score.json"


@dataclass
class SuccessScore:
    """A two-layer tanh network: standardised terms in, the log-odds of success out."""

    mean: np.ndarray
    scale: np.ndarray
    layers: list[tuple[np.ndarray, np.ndarray]]
    card: dict
    path: Path | None = None
    sha256: str = ""
    features: tuple[str, ...] = FEATURES
    """The terms read, in order (the oracle's own :data:`FEATURES`; a study may try others)."""

    def inputs(self, terms: dict[str, np.ndarray]) -> np.ndarray:
        x = np.stack([np.asarray(terms[name], float) for name in self.features], 1)
        x = np.where(np.isfinite(x), x, self.mean)  # a missing term reads as its average
        return (x - self.mean) / self.scale

    def __call__(self, terms: dict[str, np.ndarray]) -> np.ndarray:
        return self._forward(self.inputs(terms))[-1][:, 0]

    def _forward(self, x: np.ndarray) -> list[np.ndarray]:
        outputs = [x]
        for index, (weight, bias) in enumerate(self.layers):
            z = outputs[-1] @ weight + bias
            outputs.append(np.tanh(z) if index < len(self.layers) - 1 else z)
        return outputs

    @classmethod
    def fit(cls, terms: dict[str, np.ndarray], success: np.ndarray, hidden: int = 16, iterations: int = 1500,
            learning_rate: float = 0.01, l2: float = 1e-3, seed: int = 0,
            features: tuple[str, ...] = FEATURES) -> SuccessScore:
        """Full-batch Adam on the mean cross-entropy plus ``l2`` times the squared weights."""
        x = np.stack([np.asarray(terms[name], float) for name in features], 1)
        mean = np.nanmean(x, 0)
        x = np.where(np.isfinite(x), x, mean)
        scale = x.std(0) + 1e-9
        rng = np.random.default_rng(seed)
        sizes = (len(features), hidden, hidden, 1)
        layers = [(rng.normal(0, 1 / np.sqrt(a), (a, b)), np.zeros(b)) for a, b in itertools.pairwise(sizes)]
        model = cls(mean, scale, layers, {}, features=tuple(features))
        inputs, y = model.inputs(terms), np.asarray(success, float)[:, None]
        params = [p for layer in layers for p in layer]
        first = [np.zeros_like(p) for p in params]
        second = [np.zeros_like(p) for p in params]
        for step in range(1, iterations + 1):
            outputs = model._forward(inputs)
            delta = (1 / (1 + np.exp(-outputs[-1])) - y) / len(y)
            grads: list[np.ndarray] = []
            for index in range(len(layers) - 1, -1, -1):
                weight, _ = layers[index]
                grads[:0] = [outputs[index].T @ delta + 2 * l2 * weight, delta.sum(0)]
                if index:
                    delta = (delta @ weight.T) * (1 - outputs[index] ** 2)
            for p, g, m, v in zip(params, grads, first, second, strict=True):
                m *= 0.9
                m += 0.1 * g
                v *= 0.999
                v += 0.001 * g * g
                p -= learning_rate * (m / (1 - 0.9 ** step)) / (np.sqrt(v / (1 - 0.999 ** step)) + 1e-8)
        return model

    def to_json(self) -> dict:
        return {"features": list(self.features), "mean": self.mean.tolist(), "scale": self.scale.tolist(),
                "layers": [{"weight": w.tolist(), "bias": b.tolist()} for w, b in self.layers], "card": self.card}

    @classmethod
    def load(cls, path: Path = DEFAULT_PATH) -> SuccessScore:
        raw = Path(path).read_bytes()
        data = json.loads(raw)
        if tuple(data["features"]) != FEATURES:
            raise ValueError(f"{path} scores the terms {data['features']}, not the oracle's {list(FEATURES)}")
        return cls(np.array(data["mean"]), np.array(data["scale"]),
                   [(np.array(layer["weight"]), np.array(layer["bias"])) for layer in data["layers"]], data["card"],
                   Path(path), hashlib.sha256(raw).hexdigest())
