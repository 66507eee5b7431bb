"""The learned policies: a network, its weights, pre-processing and post-processing.

Weights are checkpoints written by the project's training command (``torch.save`` of a dict
with ``network``, ``backbone``, ``state_dict`` and a ``card``); by default each policy loads
``policies/weights/<name>.pt``. The model is built and loaded once per policy instance (one
per worker), then runs batched under ``no_grad`` on CUDA when there is one, else the CPU.
"""

from __future__ import annotations

import abc
import hashlib
import json
import math
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, TypedDict

import numpy as np

from harness.contract import GroundTruth, HarnessError, ImageGrasp, JawGeometry, Observation, Policy, Provenance

if TYPE_CHECKING:
    from policies.postprocess import Candidates

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def rgb_input(crop: np.ndarray) -> np.ndarray:
    """(3, H, W) float32 from an (H, W, 3) uint8 crop, as the released code feeds it: pixels / 255
    minus the crop's scalar mean. Training uses the same function."""
    image = crop.astype(np.float32) / 255.0
    return (image - image.mean()).transpose(2, 0, 1)


def depth_input(crop: np.ndarray) -> np.ndarray:
    """(1, H, W) float32 for GG-CNN: depth minus its mean, clipped to [-1, 1]."""
    depth = crop.astype(np.float32)
    return np.clip(depth - depth.mean(), -1.0, 1.0)[None]


def cpu_has_bf16_matrix_units() -> bool:
    """Intel AMX or AVX-512 BF16: where oneDNN runs bfloat16 convolutions several times faster."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


def resolve_precision(precision: str, device_type: str) -> str:
    """``fp32``, ``bf16`` (autocast), or ``auto``: bf16 on CUDA and on CPUs with bf16 matrix units,
    fp32 elsewhere. Weights stay fp32; bf16 changes outputs by well under a percent."""
    if precision not in ("auto", "fp32", "bf16"):
        raise HarnessError(f"precision must be auto, fp32 or bf16, got {precision!r}")
    if precision != "auto":
        return precision
    return "bf16" if device_type == "cuda" or cpu_has_bf16_matrix_units() else "fp32"


class CompactSize(TypedDict):
    backbone: str
    channels: int


COMPACT: CompactSize = {"backbone": "resnet18", "channels": 64}
"""The compact size that trains and runs on a CPU (ResNet-18, decoders and heads at 64 channels)."""


def build_network(kind: str, backbone: str = COMPACT["backbone"], **options):
    from policies.networks import GGCNN, AFFGANet, TriangleNet

    if kind == "affga":
        return AFFGANet(backbone, **options)
    if kind == "triangle":
        return TriangleNet(backbone, **options)
    if kind == "rectangle":
        return GGCNN()
    raise HarnessError(f"unknown network {kind!r}; available: affga, triangle, rectangle")


def pack_state_dict(state: dict) -> dict:
    """Weights to ship small: convolution and linear weights as int8 with one float scale per output
    channel (symmetric), everything else in half precision; :func:`unpack_state_dict` inverts it."""
    import torch

    packed = {}
    for name, tensor in state.items():
        tensor = tensor.detach().cpu()
        if tensor.is_floating_point() and tensor.ndim >= 2:
            flat = tensor.float().reshape(tensor.shape[0], -1)
            scale = flat.abs().amax(dim=1).clamp_min(1e-12) / 127.0
            packed[name] = {"int8": (flat / scale[:, None]).round().clamp(-127, 127).to(torch.int8)
                            .reshape(tensor.shape), "scale": scale}
        elif tensor.is_floating_point():
            packed[name] = tensor.half()
        else:
            packed[name] = tensor
    return packed


def unpack_state_dict(state: dict) -> dict:
    out = {}
    for name, value in state.items():
        if isinstance(value, dict) and "int8" in value:
            q = value["int8"].float()
            out[name] = q * value["scale"].reshape(-1, *([1] * (q.ndim - 1)))
        else:
            out[name] = value.float() if value.is_floating_point() else value
    return out


def load_checkpoint(path: Path, kind: str):
    """The network stored in a checkpoint; errors say what is wrong with the file."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise HarnessError(f"no weights at {path}: pass --weights PATH to a {kind} checkpoint of this project "
                           "(make one with `python -m harness train`; the shipped ones live in policies/weights)")
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:
        raise HarnessError(f"{path} is not a readable checkpoint: {exc}") from exc
    if not isinstance(checkpoint, dict) or "state_dict" not in checkpoint:
        raise HarnessError(f"{path} holds no 'state_dict': not a checkpoint of this project")
    if checkpoint.get("network", kind) != kind:
        raise HarnessError(f"{path} holds a {checkpoint['network']!r} network, not {kind!r}")
    network = build_network(kind, checkpoint.get("backbone", "resnet18"), **checkpoint.get("options", {}))
    try:
        network.load_state_dict(unpack_state_dict(checkpoint["state_dict"]))
    except (RuntimeError, AttributeError, KeyError) as exc:
        raise HarnessError(f"weights in {path} do not match the {kind} network "
                           f"(backbone {checkpoint.get('backbone')}): {str(exc)[:300]}") from exc
    return network.eval()


SETTING_BOUNDS = {"widen": (0.0, False, "a positive factor"), "blur": (0.0, True, "zero or more pixels"),
                  "wider": (1.0, True, "a factor of 1 or more"), "angles": (1.0, True, "a whole number, 1 or more"),
                  "centre": (0.0, True, "0 (off) or 1 (on)"), "fallback": (0.0, True, "0 (off) or 1 (on)"),
                  "deeper": (0.0, True, "a whole number of depth steps, 0 (off) to 10")}
"""Each read-out setting's least value, whether that value is allowed, and how an error says so."""
READ_OUT = ("widen", "blur", "wider", "angles", "centre")
"""The settings that shape the candidates read from the maps (``deeper`` is how the harness chooses among
them; ``fallback`` a rule on top of both, never calibrated)."""
WHOLE_SETTINGS = {"angles": math.inf, "centre": 1.0, "fallback": 1.0, "deeper": 10.0}
"""Settings that count or switch something, so take whole numbers only, and the most each takes."""


def check_setting(name: str, value, where: str) -> float:
    """A read-out setting checked against :data:`SETTING_BOUNDS`; ``where`` begins the error."""
    least, inclusive, bound = SETTING_BOUNDS[name]
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    whole = name not in WHOLE_SETTINGS or (number.is_integer() and number <= WHOLE_SETTINGS[name])
    if not (number >= least if inclusive else number > least) or not whole:
        raise HarnessError(f"{where}: {name} must be {bound}, got {value!r}")
    return number


def _with_wider(grasps: Candidates, factor: float) -> Candidates:
    """Each candidate followed by itself ``factor`` times wider, a hair less confident, so that a grasp
    eq. 11 refuses because a jaw would land on the object is tried wider at the same pixel before the
    next pixel is tried (1: the candidates as they are)."""
    if factor == 1.0:
        return grasps

    def pairs(column: np.ndarray, copy: np.ndarray) -> np.ndarray:
        return np.stack([column, copy], axis=1).reshape(-1)

    return replace(grasps, u=pairs(grasps.u, grasps.u), v=pairs(grasps.v, grasps.v),
                   theta=pairs(grasps.theta, grasps.theta), width_px=pairs(grasps.width_px, grasps.width_px * factor),
                   confidence=pairs(grasps.confidence, np.nextafter(grasps.confidence, 0)))


def with_fallback(primary: Candidates, fallback: Candidates) -> Candidates:
    """``primary``, then the grasps of ``fallback`` it lacks, in their own order, each at most a hair less
    confident than the least confident of ``primary``: the harness ranks by confidence (a stable sort), so
    a fallback grasp is tried only once every primary one has been refused, and a step abstains only when
    neither read-out offers a grasp that converts."""
    if not len(primary):
        return fallback
    below = np.nextafter(primary.confidence.min(), 0)
    added = lacking(primary, fallback)
    return primary.then(replace(added, confidence=np.minimum(added.confidence, below)))


def lacking(have: Candidates, grasps: Candidates) -> Candidates:
    """The candidates of ``grasps`` that ``have`` lacks, in their order."""
    known = set(have.identities())
    return grasps.take(np.flatnonzero(np.array([key not in known for key in grasps.identities()], bool)))


class _NetworkPolicy(Policy):
    kind: ClassVar[str]
    input_size: ClassVar[int]
    released_blur: ClassVar[float] = 1.0
    """The blur (px) of the released code's read-out: AFFGA-Net's, which paper B's network shares."""
    angle_bins: ClassVar[bool] = True
    """The network classifies angles into bins (so that ``angles`` can read more than the best)."""
    widen: float
    blur: float
    wider: float
    angles: float
    centre: float
    deeper: float

    def __init__(self, weights: str | Path | None = None, device: str | None = None, precision: str = "auto",
                 candidates: str = "all", widen: float | None = None, blur: float | None = None,
                 wider: float | None = None, angles: int | None = None, centre: int | None = None,
                 deeper: int | None = None, fallback: int = 1, network=None) -> None:
        """``candidates``: how grasps are read from the confidence map: every pixel above 0.5, best first
        (paper A's eq. 11 maximises over all of them), its local maxima (``peaks``) or its maximum
        (``max``). ``widen``: a factor on every predicted width (a network that predicts too narrow
        sets a jaw on the object, and eq. 11 refuses the grasp); by default the weights' card says it
        (its ``widen``, measured in physics), else 1. ``blur``: the standard deviation (px) of the
        Gaussian blur on the confidence map before its pixels are ranked; by default the card's
        ``blur``, else the released code's (:attr:`released_blur`). ``wider``: each candidate is
        followed by a copy this many times wider (by default the card's ``wider``, else 1: none).
        ``angles``: how many distinct angles are read at each pixel, the best first (by default the
        card's ``angles``, else 1; :func:`policies.postprocess.oar_read`). ``centre``: 1 ranks each
        confident region's pixels from its centre outwards, the regions by their peaks (by default the
        card's ``centre``, else 0: every pixel by its own confidence). ``deeper``: N asks the harness to
        execute a grasp that something stops within N depth steps of the surface only where no later
        candidate comes down deeper (:meth:`defers_shallow_grasps`; by default the card's ``deeper``,
        else 0). ``fallback``: 1 (the default) follows
        the candidates of a hand's calibrated read-out, where it differs from the released one, by the
        released read-out's (:func:`with_fallback`), so that a pile state in which a calibrated setting
        (a wider blur, wider widths) leaves no grasp that converts is not a certain failure; training's
        check and the calibration measure each read-out alone (0). With it, :meth:`plan_again` reads
        every angle where nothing planned converts. ``network``: a network in memory
        instead of weights on disk (training validates through the same plan code); it runs in fp32
        on ``device``."""
        import torch

        self.candidates = candidates
        self.fallback = check_setting("fallback", fallback, self.name) == 1
        given = {"widen": widen, "blur": blur, "wider": wider, "angles": angles, "centre": centre, "deeper": deeper}
        for name, value in given.items():
            setattr(self, name, self.released(name) if value is None else check_setting(name, value, self.name))
        self.by_hand: dict[str, dict[str, float]] = {name: {} for name in given}
        """Per-hand values of a setting the card calibrated per hand (``widen_by_hand``, ``blur_by_hand``...)."""
        self._proposed: tuple | None = None
        """The last plan's observation, hand, maps and candidates, for :meth:`plan_again` in the same step."""
        if candidates not in ("all", "peaks", "max"):
            raise HarnessError(f"{self.name}: candidates must be all, peaks or max, got {candidates!r}")
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        if network is not None:
            self.network, self.weights, self.weights_sha256, self.precision = network, "(in memory)", "", "fp32"
            self.trained_on: str | None = None
            self._check_angle_bins(self.name)
            return
        path = Path(weights) if weights else self.default_weights()
        self.precision = resolve_precision(precision, self.device.type)
        # channels_last: oneDNN's faster convolution layout on CPUs (measured 1.5-4x here).
        self.network = load_checkpoint(path, self.kind).to(self.device, memory_format=torch.channels_last)
        self.weights = str(path)
        self.weights_sha256 = file_sha256(path)
        card_path = path.with_suffix(".card.json")
        card = json.loads(card_path.read_text()) if card_path.is_file() else {}
        self.trained_on = card.get("data_spec", {}).get("set_name")
        for name, value in given.items():
            if value is None:  # an option given wins over the card, for every hand
                if name in card:
                    setattr(self, name, check_setting(name, card[name], str(card_path)))
                self.by_hand[name] = {hand: check_setting(name, v, f"{card_path} ({name}_by_hand, {hand})")
                                      for hand, v in card.get(f"{name}_by_hand", {}).items()}
        self._check_angle_bins(self.name if angles is not None else str(card_path))

    @classmethod
    def released(cls, name: str) -> float:
        """A read-out setting as the released code reads out (no option, no card): the network's own
        widths, its blur, no wider copies, the best angle bin, pixel by pixel, the first grasp that converts.
        A calibration's neutral value."""
        return {"widen": 1.0, "blur": cls.released_blur, "wider": 1.0, "angles": 1.0, "centre": 0.0,
                "deeper": 0.0}[name]

    def _check_angle_bins(self, where: str) -> None:
        """A network without angle bins has one angle per pixel to read."""
        if not self.angle_bins and {self.angles, *self.by_hand["angles"].values()} != {1.0}:
            raise HarnessError(f"{where}: angles must be 1, since {self.name}'s network predicts no angle bins")

    def setting(self, name: str, jaws: JawGeometry) -> float:
        """``widen``, ``blur``, ``wider``, ``angles``, ``centre`` or ``deeper`` for the hand ``jaws`` belongs to."""
        return self.by_hand[name].get(jaws.hand, getattr(self, name))

    def defers_shallow_grasps(self, jaws: JawGeometry) -> int:
        return int(self.setting("deeper", jaws))

    def plan(self, observation: Observation, jaws: JawGeometry,
             ground_truth: GroundTruth | None = None) -> list[ImageGrasp]:
        """The hand's read-out of the network's maps, and the released read-out's after it (``fallback``)."""
        maps = self._maps(observation)
        chosen = {name: self.setting(name, jaws) for name in READ_OUT}
        grasps = self._read(maps, jaws, chosen)
        released = {name: self.released(name) for name in READ_OUT}
        if self.fallback and chosen != released:
            grasps = with_fallback(grasps, self._read(maps, jaws, released))
        self._proposed = (observation, jaws, maps, grasps)
        return grasps.grasps()

    def plan_again(self, observation: Observation, jaws: JawGeometry) -> list[ImageGrasp]:
        """With ``fallback``: the hand's read-out at each pixel's other angles, every one the angle map
        separates (:data:`policies.postprocess.EVERY_ANGLE`), less what :meth:`plan` proposed. Asked only
        when nothing planned converts: a pile whose best angles all put a jaw on a neighbour may have
        grasps turned the other way, and reading them at every step would multiply the candidates."""
        from policies.postprocess import EVERY_ANGLE, Candidates

        chosen = {name: self.setting(name, jaws) for name in READ_OUT}
        if not self.fallback or not self.angle_bins or chosen["angles"] >= EVERY_ANGLE:
            return []
        seen, hand, maps, proposed = self._proposed or (None, None, None, Candidates.empty())
        if seen is not observation or hand != jaws:
            maps, proposed = self._maps(observation), Candidates.empty()
        return lacking(proposed, self._read(maps, jaws, chosen | {"angles": float(EVERY_ANGLE)})).grasps()

    def reset(self, rng: np.random.Generator) -> None:
        self._proposed = None  # a new step: the maps are not kept past it
        super().reset(rng)

    @abc.abstractmethod
    def _maps(self, observation: Observation) -> tuple:
        """The network's output maps for ``observation``, and what reading them needs (crop, scale)."""

    @abc.abstractmethod
    def _read(self, maps: tuple, jaws: JawGeometry, settings: dict[str, float]) -> Candidates:
        """Image grasps from :meth:`_maps`'s output with the read-out ``settings`` (:data:`READ_OUT`)."""

    def provenance(self) -> Provenance:
        settings: dict = {"candidates": self.candidates, "widen": self.widen, "blur": self.blur, "wider": self.wider,
                          "angles": self.angles, "centre": self.centre, "deeper": self.deeper,
                          "fallback": int(self.fallback)}
        settings.update({f"{name}_by_hand": values for name, values in self.by_hand.items() if values})
        return Provenance(self.weights, self.weights_sha256, self.precision, self.trained_on, settings)

    @classmethod
    def default_weights(cls) -> Path:
        return WEIGHTS_DIR / f"{cls.kind}.pt"

    def _crop(self, observation: Observation) -> tuple[int, int]:
        """Top-left corner of the centred square crop the network sees."""
        height, width = observation.depth.shape
        size = self.input_size
        if height < size or width < size:
            raise HarnessError(f"{self.name} needs at least {size} x {size} images, got {width} x {height}")
        return (height - size) // 2, (width - size) // 2

    def _run(self, tensor, gathered: tuple[int, ...] = ()) -> list:
        """The network's output maps as float32 numpy, those numbered in ``gathered`` as
        :class:`_Gathered` maps (converted only where they are read)."""
        import torch

        with torch.no_grad(), torch.autocast(self.device.type, dtype=torch.bfloat16,
                                             enabled=self.precision == "bf16"):
            outputs = self.network(tensor.to(self.device, memory_format=torch.channels_last))
            return [_Gathered(t[0]) if k in gathered else t.float().cpu().numpy()[0] for k, t in enumerate(outputs)]

    def _rgb_input(self, observation: Observation):
        """The centred RGB crop as the released code feeds it (pixels / 255 minus the crop's mean), its
        corner, and metres per pixel at the median depth (to map the gripper's jaws into the image)."""
        import torch

        top, left = self._crop(observation)
        crop = rgb_input(observation.rgb[top:top + self.input_size, left:left + self.input_size])
        metres_per_px = float(np.median(observation.depth)) / observation.intrinsics.fx
        return torch.from_numpy(np.ascontiguousarray(crop)).unsqueeze(0), top, left, metres_per_px

    def _shift(self, grasps: Candidates, top: int, left: int, settings: dict[str, float]) -> Candidates:
        """From the crop to the image, each width widened by ``widen``, with ``wider`` copies (``settings``)."""
        shifted = replace(grasps, u=grasps.u + left, v=grasps.v + top, width_px=grasps.width_px * settings["widen"])
        return _with_wider(shifted, settings["wider"])


class _Gathered:
    """A network's output map converted to float32 numpy only where it is indexed: the candidates read
    the 120-bin angle map at a few thousand pixels, and converting all of it cost 18 ms a step. The
    columns ``[:, rows, cols]`` once read are kept, so that a second read-out (the fallback) converts
    only the pixels the first did not read."""

    def __init__(self, tensor) -> None:
        self.tensor = tensor
        self.shape = tuple(tensor.shape)
        self._slot = np.full(self.shape[1:], -1, np.int64)
        self._columns = np.zeros((self.shape[0], 0), np.float32)

    def __getitem__(self, key) -> np.ndarray:
        if not (isinstance(key, tuple) and len(key) == 3 and key[0] == slice(None)):
            return self.tensor[key].float().cpu().numpy()
        rows, cols = np.asarray(key[1]), np.asarray(key[2])
        fresh = self._slot[rows, cols] < 0
        if fresh.any():
            pixels = np.unique(np.ravel_multi_index((rows[fresh], cols[fresh]), self.shape[1:]))
            new_rows, new_cols = np.unravel_index(pixels, self.shape[1:])
            self._slot[new_rows, new_cols] = self._columns.shape[1] + np.arange(len(pixels))
            read = self.tensor[:, new_rows, new_cols].float().cpu().numpy()
            self._columns = np.concatenate([self._columns, read], axis=1)
        return self._columns[:, self._slot[rows, cols]]


def released_setting(policy: Policy, name: str) -> float:
    """A network policy's read-out setting ``name`` as released (:meth:`_NetworkPolicy.released`)."""
    if not isinstance(policy, _NetworkPolicy):
        raise HarnessError(f"{policy.name} is not a network policy: it has no read-out setting {name!r}")
    return policy.released(name)


def policy_for_network(kind: str, network, device) -> _NetworkPolicy:
    """A policy around a network in memory (training validates through the same plan code), its read-out
    measured alone (no ``fallback``)."""
    cls = {c.kind: c for c in (AFFGAPolicy, TrianglePolicy, RectanglePolicy)}[kind]
    return cls(device=str(device), network=network, fallback=0)


class AFFGAPolicy(_NetworkPolicy):
    """AFFGA-Net on a 320 x 320 RGB crop: pixel-level OAR-models."""

    name = "affga"
    kind = "affga"
    representation = "OAR"
    inputs = "rgb"
    input_size = 320
    width_scale = 200.0
    """Predicted width = sigmoid x 200 px (the released code's normalisation; the paper says 400)."""

    def _maps(self, observation: Observation) -> tuple:
        tensor, top, left, metres_per_px = self._rgb_input(observation)
        confidence, angles, width = self._run(tensor, gathered=(1,))
        return _sigmoid(confidence[0]), angles, _sigmoid(width[0]), top, left, metres_per_px

    def _read(self, maps: tuple, jaws: JawGeometry, settings: dict[str, float]) -> Candidates:
        from policies.postprocess import oar_read

        confidence, angles, width, top, left, metres_per_px = maps
        oars = oar_read(confidence, angles, width, self.width_scale, jaws.d1 / metres_per_px,
                        jaws.d2 / metres_per_px, mode=self.candidates, sigma=settings["blur"],
                        angle_modes=int(settings["angles"]), centred=settings["centre"] == 1)
        return self._shift(oars, top, left, settings)


class TrianglePolicy(_NetworkPolicy):
    """Paper B's improved DeeplabV3+ on a 320 x 320 RGB crop: triangles."""

    name = "triangle"
    kind = "triangle"
    representation = "triangle"
    inputs = "rgb"
    input_size = 320
    width_scale = 200.0

    def _maps(self, observation: Observation) -> tuple:
        tensor, top, left, metres_per_px = self._rgb_input(observation)
        confidence, angles, width = self._run(tensor, gathered=(1,))
        grasp_probability = np.exp(confidence[1]) / np.exp(confidence).sum(axis=0)
        return grasp_probability, angles, width[0], top, left, metres_per_px

    def _read(self, maps: tuple, jaws: JawGeometry, settings: dict[str, float]) -> Candidates:
        from policies.postprocess import triangle_read

        grasp_probability, angles, width, top, left, metres_per_px = maps
        triangles = triangle_read(grasp_probability, angles, width, self.width_scale, jaws.d2 / metres_per_px,
                                  jaws.d1 / metres_per_px, mode=self.candidates, sigma=settings["blur"],
                                  angle_modes=int(settings["angles"]), centred=settings["centre"] == 1)
        return self._shift(triangles, top, left, settings)


class RectanglePolicy(_NetworkPolicy):
    """GG-CNN on a 300 x 300 depth crop: rectangles for a parallel jaw (the KG-3 uses it as one).

    Its quality map is read at every pixel above 0.5, as the other networks' are. The released code's
    local maxima (``candidates="peaks"``: at least 20 px apart, above 0.2, at most 20) left 27-40 % of
    Table V's steps without a usable grasp, a jaw's footprint blocked at every peak.
    """

    name = "rectangle"
    kind = "rectangle"
    representation = "rectangle"
    inputs = "depth"
    input_size = 300
    width_scale = 150.0
    released_blur = 2.0
    angle_bins = False
    plans_for = "parallel"
    """GG-CNN plans parallel-jaw grasps only; with the three-finger hand they are executed as such."""

    def _maps(self, observation: Observation) -> tuple:
        import torch

        top, left = self._crop(observation)
        depth = depth_input(observation.depth[top:top + self.input_size, left:left + self.input_size])
        quality, cos2, sin2, width = self._run(torch.from_numpy(depth)[None])
        return quality[0], cos2[0], sin2[0], width[0], top, left

    def _read(self, maps: tuple, jaws: JawGeometry, settings: dict[str, float]) -> Candidates:
        from policies.postprocess import rectangle_read

        quality, cos2, sin2, width, top, left = maps
        rectangles = rectangle_read(quality, cos2, sin2, width, self.width_scale, mode=self.candidates,
                                    sigma=settings["blur"], centred=settings["centre"] == 1)
        return self._shift(rectangles, top, left, settings)
