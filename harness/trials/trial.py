"""One trial, as the papers run it: observe, let the policy plan, select a grasp, execute.

Selection follows paper A: candidates with confidence above the threshold, best first; the
first that passes the image-to-world conversion (eq. 11 and the jaw-footprint check) is
executed. Every refusal is kept, so a table can say why a policy proposed nothing usable.
"""

from __future__ import annotations

import signal
import threading
import time
import traceback
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np

from harness.contract import FailedGrasp, ImageGrasp, Observation, Policy, surface_heights
from harness.sim.camera import OverheadCamera, denoise_depth
from harness.sim.execution import AttemptRecord, Executor
from harness.trials.conversion import Conversion, ConversionSettings, eq11_screen, image_to_world
from harness.trials.rehearsal import Rehearsals, descent_for, planned_target, privileged_truth

NO_GRASP = "no_grasp"
FLOOR_BAND_M = 0.004
"""Heights this close above the bin floor are the floor: four times the D435i's error at the camera's
height after :func:`harness.sim.camera.denoise_depth` (3.4 mm RMS filtered to about 1 mm)."""
POLICY_ERROR = "policy_error"


@dataclass
class TrialResult:
    outcome: str
    """An :class:`harness.sim.execution.Outcome` value, ``no_grasp`` or ``policy_error``."""
    candidate: ImageGrasp | None = None
    conversion: Conversion | None = None
    attempt: AttemptRecord | None = None
    candidates: int = 0
    rejections: list[str] = field(default_factory=list)
    planning_seconds: float = 0.0
    detail: str = ""
    target: str | None = None
    """The object under the chosen grasp pixel at planning time (the harness's segmentation)."""
    observation: Observation | None = field(default=None, repr=False)
    """What the policy saw (kept for snapshots, never written to tables)."""
    rehearsals: int = 0
    """Attempts the policy rehearsed in physics before this step's (privileged policies only)."""


def select_grasp(candidates: list[ImageGrasp], conversion_for, confidence_threshold: float,
                 screen=None, reasons: int = 10,
                 shallow_m: float | None = None) -> tuple[int | None, Conversion | None, list[str]]:
    """The first candidate above the threshold (by confidence) that converts.

    ``screen`` (candidates -> bool array, e.g. :func:`harness.trials.conversion.eq11_screen`) skips the
    candidates that cannot convert without converting them one by one; the first ``reasons``
    refusals are still explained exactly. It is asked in rank order, in batches that grow
    (:data:`SCREEN_BATCHES`): a dense network's ten thousand candidates are seldom all needed.

    ``shallow_m``: a grasp whose hand something other than the floor stops no more than this below the
    grasp point's surface (:meth:`Conversion.shallow`: the pads would pinch only the object's top) is
    executed only where no candidate ranked after it converts deeper; the first of those is then.
    """
    rejections: list[str] = []
    confidence = np.fromiter((c.confidence for c in candidates), dtype=float, count=len(candidates))
    ranked = np.argsort(-confidence, kind="stable")  # NaN last
    above = int(np.count_nonzero(confidence[ranked] > confidence_threshold))
    possible = np.ones(above, bool)
    screened = 0
    shallow: tuple[int, Conversion] | None = None
    for position in range(above):
        if screen is not None and position == screened and len(rejections) >= reasons:
            batch = ranked[screened:min(above, screened + _screen_batch(screened))].tolist()
            possible[screened:screened + len(batch)] = screen([candidates[i] for i in batch])
            screened += len(batch)
        if not possible[position] and len(rejections) >= reasons:
            continue
        index = int(ranked[position])
        conversion = conversion_for(candidates[index])
        if conversion.grasp is not None:
            if shallow_m is None or not conversion.shallow(shallow_m):
                return index, conversion, rejections
            shallow = shallow or (index, conversion)
        elif len(rejections) < reasons:
            rejections.append(f"#{index}: {conversion.reason}")
        if screened <= position:
            screened = position + 1  # explained exactly: the screen need not see it
    if shallow is not None:
        return shallow[0], shallow[1], rejections
    for index in ranked[above:above + max(0, reasons - len(rejections))].tolist():
        rejections.append(f"#{index}: confidence {candidates[index].confidence:.2f} <= {confidence_threshold}")
    return None, None, rejections


SHALLOW_SLACK_M = 5e-4
"""A shallow grasp comes down at most its policy's number of depth steps (:class:`ConversionSettings`),
give or take this."""
SCREEN_BATCHES = (64, 4)
"""The first screened batch, and the factor each next one grows by."""
EXPLAINED_REFUSALS = 2
"""How many of a step's first refusals are explained exactly (its row names them) before the rest are
screened: each is a full conversion."""


def _screen_batch(screened: int) -> int:
    first, growth = SCREEN_BATCHES
    return max(first, screened * (growth - 1))


class PolicyTimeout(BaseException):
    """Raised inside a policy that plans too long (a BaseException, so a policy's own ``except
    Exception`` cannot swallow it)."""


@contextmanager
def time_limit(seconds: float):
    """Interrupt the block after ``seconds`` with :class:`PolicyTimeout` (SIGALRM, so only in a
    process's main thread, where every runner worker plans; elsewhere the block runs unlimited)."""
    if seconds <= 0 or threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return

    def expire(signum, frame):
        raise PolicyTimeout(f"the policy was still planning after {seconds:g} s (protocol field policy_timeout_s)")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def run_trial(executor: Executor, camera: OverheadCamera, policy: Policy, target: int | None = None,
              confidence_threshold: float = 0.5, settings: ConversionSettings = ConversionSettings(),
              hold_seconds: float = 0.0, timeout_s: float = 0.0, rgb: bool | None = None,
              require_target: bool = True, depth_rng: np.random.Generator | None = None,
              blocked: Sequence[ImageGrasp] = (), failed: Sequence[FailedGrasp] = (),
              multiple_counts: bool = False, shallow_last: bool = False,
              reasons: int = EXPLAINED_REFUSALS) -> TrialResult:
    """``rgb``: render colour (None: only if the policy's inputs include it; depth-only policies then
    see a black image and the attempt skips a render). ``depth_rng`` draws the depth noise of this
    step, if the camera has a noise model. ``target`` (an object index) is what an oracle is told to
    grasp; the attempt is judged against the object under the chosen grasp pixel. ``blocked``: the
    grasps blocked here since anything last moved, ``failed`` the set's latest failures (privileged
    policies see both in the truth). ``multiple_counts``: the protocol credits several objects in one grasp
    (what a rehearsal reports as counted). ``shallow_last`` (or the policy's own
    :meth:`~harness.contract.Policy.defers_shallow_grasps`): an unprivileged policy's candidate whose hand
    something other than the floor would stop within one depth step of the grasp point's surface (or
    within as many as the policy says) is executed only where no later candidate goes deeper
    (:func:`select_grasp`); a privileged policy is told each candidate's
    descent and orders by it itself. Where none of the policy's candidates can be executed, it is asked
    once more (:meth:`~harness.contract.Policy.plan_again`) before the step abstains. ``reasons``: how
    many of the first refusals are explained (:func:`select_grasp`)."""
    scene = executor.scene
    colour = "rgb" in policy.inputs if rgb is None else rgb
    observation, clean_depth = camera.observe_with_clean_depth(colour, depth_rng)
    jaws = executor.gripper.jaws()
    # The harness's own perception reads heights from filtered depth when the camera is noisy, and
    # takes what lies within the filtered error of the bin floor for the floor, as a robot that knows
    # its bin's height does; otherwise the footprint checks would see the floor's noise as obstacles.
    perceived = observation if camera.noise is None else replace(observation, depth=denoise_depth(observation.depth))
    heights = surface_heights(perceived)
    if camera.noise is not None:
        heights[heights < scene.arena.floor_z + FLOOR_BAND_M] = scene.arena.floor_z

    def convert(candidate: ImageGrasp) -> Conversion:
        return image_to_world(candidate, perceived, jaws, scene.arena.floor_z, settings, heights)

    def eq11(candidates: Sequence[ImageGrasp]) -> np.ndarray:
        return eq11_screen(list(candidates), perceived, scene.arena.floor_z, settings, heights, jaws)

    segmentation: np.ndarray | None = None
    truth, rehearsals = None, None
    if policy.needs_ground_truth:
        segmentation = camera.segmentation()
        rehearsals = Rehearsals(executor, convert, segmentation, require_target, multiple_counts)
        truth = privileged_truth(executor, clean_depth, observation, target, segmentation, descent_for(convert, eq11),
                                 rehearsals, blocked, failed)
    planning = 0.0

    def proposals(call) -> list[ImageGrasp] | TrialResult:
        """``call``'s candidates, or the step's ``policy_error``; the time limit covers every call."""
        nonlocal planning
        start = time.perf_counter()
        try:
            with time_limit(max(timeout_s - planning, 1e-3) if timeout_s > 0 else 0.0):
                return list(call())
        except PolicyTimeout as exc:
            detail = f"PolicyTimeout: {exc}"
        except Exception as exc:  # a third-party policy's failure is recorded, never fatal
            detail = f"{type(exc).__name__}: {exc}; {traceback.format_exc(limit=2)}"
        finally:
            planning += time.perf_counter() - start
        return TrialResult(POLICY_ERROR, detail=detail, planning_seconds=planning, observation=observation,
                           rehearsals=_count(rehearsals))

    candidates = proposals(lambda: policy.plan(observation, jaws, truth))
    if isinstance(candidates, TrialResult):
        return candidates
    steps = 0 if policy.needs_ground_truth else max(int(shallow_last), int(policy.defers_shallow_grasps(jaws)))
    shallow_m = steps * settings.depth_step_m + SHALLOW_SLACK_M if steps > 0 else None
    index, conversion, rejections = select_grasp(candidates, convert, confidence_threshold, screen=eq11,
                                                 reasons=reasons, shallow_m=shallow_m)
    if index is None:  # nothing could be executed: the policy may propose more (Policy.plan_again)
        more = proposals(lambda: policy.plan_again(observation, jaws))
        if isinstance(more, TrialResult):
            return more
        if more:
            later, conversion, _ = select_grasp(more, convert, confidence_threshold, screen=eq11, reasons=0,
                                                shallow_m=shallow_m)
            index = None if later is None else len(candidates) + later
            candidates += more
    if index is None or conversion is None or conversion.grasp is None:
        detail = "the policy proposed nothing" if not candidates else f"none of {len(candidates)} candidates was usable"
        return TrialResult(NO_GRASP, candidates=len(candidates), rejections=rejections, planning_seconds=planning,
                           detail=detail, observation=observation, rehearsals=_count(rehearsals))
    chosen = candidates[index]
    planned = planned_target(camera.segmentation() if segmentation is None else segmentation, chosen.u, chosen.v)
    record = executor.attempt(conversion.grasp, hold_seconds=hold_seconds, target=planned,
                              require_target=require_target)
    detail = record.detail
    if rehearsals is not None and rehearsals.count and record.outcome.value != "success":
        detail = "; ".join(text for text in (detail, rehearsals.summary()) if text)
    return TrialResult(record.outcome.value, chosen, conversion, record, len(candidates), rejections, planning,
                       detail, target=record.target, observation=observation, rehearsals=_count(rehearsals))


def _count(rehearsals: Rehearsals | None) -> int:
    return rehearsals.count if rehearsals is not None else 0


def draw_grasp(rgb, grasp: ImageGrasp | None, label: str = ""):
    """The image with the chosen grasp drawn as the papers draw an OAR: jaw line, arrow to the d1 jaw."""
    import math

    from PIL import Image, ImageDraw

    image = Image.fromarray(rgb)
    draw = ImageDraw.Draw(image)
    if grasp is not None:
        dx, dy = math.cos(grasp.theta) * grasp.width_px / 2, -math.sin(grasp.theta) * grasp.width_px / 2
        draw.line([(grasp.u - dx, grasp.v - dy), (grasp.u + dx, grasp.v + dy)], fill=(255, 0, 0), width=3)
        draw.ellipse([grasp.u + dx - 4, grasp.v + dy - 4, grasp.u + dx + 4, grasp.v + dy + 4], fill=(255, 255, 0))
        draw.ellipse([grasp.u - 3, grasp.v - 3, grasp.u + 3, grasp.v + 3], fill=(0, 0, 255))
    if label:
        draw.text((8, 8), label, fill=(0, 0, 0))
    return image


def grasp_once(set_name: str, object_name: str, policy: Policy, gripper_name: str, seed: int,
               recorder_factory=None, hold_seconds: float = 0.0):
    """Drop one object of a set at a seeded random pose and make one trial at it.

    Returns the result, the scene and the recorder (if ``recorder_factory`` made one).
    """
    from harness.contract import ObjectSetError
    from harness.sim import assets
    from harness.sim.world import build_world

    object_set = assets.load_object_set(set_name)
    specs = {spec.name: spec for spec in object_set.objects}
    if object_name not in specs:
        raise ObjectSetError(f"object set {set_name!r} has no object {object_name!r}; "
                             f"it has: {', '.join(sorted(specs))}")
    with build_world([specs[object_name]], gripper_name, rng=np.random.default_rng(seed)) as world:
        camera = world.camera  # opened before the recorder's renderer, as it always was
        recorder = recorder_factory(world.scene) if recorder_factory else None
        assert world.executor is not None  # a world built with a gripper has one
        world.executor.on_tick = recorder
        try:
            result = run_trial(world.executor, camera, policy, target=0, hold_seconds=hold_seconds, reasons=10)
        finally:
            if recorder is not None:
                recorder.finish()
    return result, world.scene, recorder
