"""``igate eval binding``: hand → person binding on composites of real photos of people.

Two or three real people side by side (:mod:`igate.analysis.people_composites`), at face
distances from overlapping (<= 1 face width) to far apart, plus a hand held in front of
the other person's face.  Every person is in turn the enrolled operator (binding does
not depend on who is enrolled, so each composite is bound once and scored once per
operator).  On each composite the real detectors run (MediaPipe face detection, Hands with
up to 4 hands, Pose only where :func:`igate.binding.bind_hands` finds geometry ambiguous),
detections are matched to the known people and hands, and per distance bin:

* ``bystander_bound_to_operator``: hands of a non-operator bound to the operator's face
  track (target 0 in every bin: a bystander's hand commanding is the failure);
* ``operator_bound``: the operator's own hands bound to her face track, overall and where
  she is unambiguous (her wrist in her own reach envelope only; target >= 95%);
* counts, with ``min_count`` per bin flagged when not met.

Costs: binding per frame (pure, target <= 0.5 ms) and Pose per call are timed here too;
``bench/binding.py`` times them side by side with the hand model.
"""

from __future__ import annotations

import itertools
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from igate.analysis.people_composites import Composite, Person, load_people, place_hand_on_face, place_side_by_side
from igate.binding import FaceRef, HandRef, bind_hands, geometry_score, hand_over_face
from igate.perception.evidence import gather_evidence
from igate.perception.tracks import face_geometry

__all__ = ["BIN_EDGES_FW", "CompositeSpec", "HandOutcome", "bind_composite", "build_composite", "composite_plan",
           "distance_bin", "run_binding_eval", "summarize"]

# Face-centre distance bins in face widths; "hand_on_face" is its own bin.
BIN_EDGES_FW = (1.0, 2.0, 3.0, 4.5, 7.0)
DISTANCES_FW = (0.8, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.5, 6.0, 8.0)
HAND_ON_FACE = "hand_on_face"


def distance_bin(d_fw: float) -> str:
    lo = 0.0
    for e in BIN_EDGES_FW:
        if d_fw <= e:
            return f"<= {e:g} fw" if lo == 0.0 else f"({lo:g}, {e:g}] fw"
        lo = e
    return f"> {BIN_EDGES_FW[-1]:g} fw"


def bin_order() -> list[str]:
    return [distance_bin(e) for e in BIN_EDGES_FW] + [distance_bin(BIN_EDGES_FW[-1] + 1), HAND_ON_FACE]


@dataclass(frozen=True)
class HandOutcome:
    """One detected hand of a composite, judged with one person as the operator."""

    composite: int
    bin: str
    operator: int  # person index
    owner: int  # person index of the hand
    operator_face_found: bool
    bound_to: int | None  # person index of the face it was bound to (None: not bound)
    detail: str
    unambiguous: bool  # the wrist lay in exactly one detected face's reach envelope (its owner's)
    unambiguous_truth: bool = False  # ... in exactly one true face's envelope (its owner's), detected or not
    face_cover: float = 0.0  # largest fraction of a detected face box the hand's box covers
    wrist_in_face: bool = False  # the wrist lies over a detected face (binding.hand_over_face: box, chin band)
    faces_rel: tuple = ()  # per detected face: person, wrist dx dy, hand box, face box height (its widths)

    @property
    def bystander_to_operator(self) -> bool:
        return self.owner != self.operator and self.bound_to == self.operator

    @property
    def operator_bound(self) -> bool:
        return self.owner == self.operator and self.bound_to == self.operator


#: A detected hand whose wrist is about as near the wrist of another person's hand as of its
#: own truth (second-nearest cost <= this times the nearest) has no known owner: two hands
#: overlap in the composite (seen: a bystander's fist drawn over the operator's pointing hand,
#: the detection 25 px from both wrists).  It is not scored, and counted.
OWNER_AMBIGUITY_RATIO = 1.5


def _ambiguous_owner(p: tuple[float, float], truth: Sequence[tuple[int, tuple[float, float], float]]) -> bool:
    costs = sorted((math.hypot(p[0] - c[0], p[1] - c[1]) / s, who) for (who, c, s) in truth)
    if len(costs) < 2:
        return False
    (c0, w0) = costs[0]
    return any(w != w0 and c <= OWNER_AMBIGUITY_RATIO * max(c0, 1e-9) for c, w in costs[1:])


def _match(points: Sequence[tuple[float, float]], truth: Sequence[tuple[int, tuple[float, float], float]],
           *, radius_units: float) -> list[int | None]:
    """Each detected point → the index of its truth (within radius_units of that truth's size) or None."""
    from scipy.optimize import linear_sum_assignment  # noqa: PLC0415

    if not points or not truth:
        return [None] * len(points)
    cost = np.array([[math.hypot(p[0] - c[0], p[1] - c[1]) / s for (_, c, s) in truth] for p in points])
    rows, cols = linear_sum_assignment(cost)
    out: list[int | None] = [None] * len(points)
    for r, c in zip(rows, cols):
        if cost[r, c] <= radius_units:
            out[r] = int(c)
    return out


def _rel(hr: HandRef, fr: FaceRef, person: int | None) -> list[Any]:
    """The hand relative to one detected face, in its widths: person, wrist (dx, dy), hand box, face box height."""
    f, (cx, cy) = fr.width_px, fr.centre_px
    b = hr.box_px or (*hr.wrist_px, *hr.wrist_px)
    x0, y0, x1, y1 = fr.box()
    return [person, round((hr.wrist_px[0] - cx) / f, 3), round((hr.wrist_px[1] - cy) / f, 3),
            *[round((v - c) / f, 3) for v, c in zip(b, (cx, cy, cx, cy))], round((y1 - y0) / f, 3)]


def bind_composite(comp: Composite, *, face_detector: Any, hand_detector: Any, pose_probe: Any | None, cfg: Any,
                   timings: dict[str, list[float]] | None = None, hidden_detector: Any | None = None) -> dict[str, Any]:
    """Detect, bind (Pose where needed) and match to the known people.  Returns per-hand facts.

    ``hidden_detector``: the re-check's detector for faces hidden beside a candidate's
    (:func:`igate.perception.pose.hidden_face_detector`); None: that pass is skipped.
    """
    from igate.perception.pose import faces_near, recheck_geometry  # noqa: PLC0415
    from igate.perception.types import Frame  # noqa: PLC0415

    frame = Frame(seq=0, image_bgr=comp.image_bgr, t_rx=0.0, t_decoded=0.0, decode_ms=0.0)
    wh = (frame.width_px, frame.height_px)
    faces = face_detector.detect(frame)
    hands = hand_detector.detect(frame)
    face_refs = [FaceRef(track_id=i + 1, centre_px=g.centre_px, width_px=g.size_px, box_px=g.box_px)
                 for i, g in enumerate(face_geometry(f) for f in faces)]
    hand_refs = [HandRef.from_reading(i + 1, h, wh) for i, h in enumerate(hands)]
    t0 = time.perf_counter()
    res = bind_hands(hand_refs, face_refs, cfg=cfg.binding)
    bind_ms = (time.perf_counter() - t0) * 1e3
    pose_calls = 0
    if res.pose_needed and pose_probe is not None and cfg.binding.pose_enabled:
        # the flight's own evidence passes (Pose, re-check, bind, whole-region Pose, bind)
        geo = recheck_geometry(cfg)
        got = gather_evidence(comp.image_bgr, hand_refs, face_refs, cfg=cfg.binding, probe=pose_probe,
                              recheck=lambda img, fr: faces_near(face_detector, img, fr, cfg.binding, tracked=face_refs,
                                                                 hidden_detector=hidden_detector, geometry=geo),
                              pose_faces=res.pose_needed, recheck_faces=res.recheck_needed, timings=timings)
        res, pose_calls = got.result, got.pose_calls
        bind_ms += got.bind_ms
    if timings is not None:
        timings.setdefault("bind_ms", []).append(bind_ms)
    face_truth, hand_truth = comp.face_truth(), comp.hand_truth(visible_only=True)
    face_idx = _match([f.centre_px for f in face_refs], face_truth, radius_units=0.5)
    hand_idx = _match([h.wrist_px for h in hand_refs], hand_truth, radius_units=1.0)
    face_person = {fr.track_id: (face_truth[i][0] if i is not None else None) for fr, i in zip(face_refs, face_idx)}
    out_hands = []
    ambiguous = 0
    for hr, i in zip(hand_refs, hand_idx):
        if i is None:
            continue  # a detection that matches no known hand (e.g. a fused pair): not scored
        if _ambiguous_owner(hr.wrist_px, hand_truth):
            ambiguous += 1  # two people's hands overlap: whose it is is unknown, so it is not scored
            continue
        b = res.of(hr.track_id)
        owner = hand_truth[i][0]
        bound_person = face_person.get(b.face_track_id) if b.face_track_id is not None else None
        unamb = len(b.candidates) == 1 and face_person.get(b.candidates[0]) == owner
        # The same test on the composite's true faces (every person's face, detected or not):
        # a wrist in a missed face's envelope too is ambiguous from the pixels, whatever the
        # frame-wide detector found.
        in_env = [who for who, c, s in face_truth
                  if geometry_score(hr, FaceRef(track_id=0, centre_px=c, width_px=s), cfg.binding) is not None]
        over = [hand_over_face(hr, fr, cfg.binding) for fr in face_refs]
        out_hands.append({"owner": owner, "bound_to": bound_person, "bound_face_unmatched": b.bound and bound_person is None,
                          "detail": b.detail, "unambiguous": unamb, "unambiguous_truth": in_env == [owner],
                          "face_cover": round(max((c for c, _ in over), default=0.0), 3),
                          "wrist_in_face": any(w for _, w in over),
                          "faces_rel": [_rel(hr, fr, face_person.get(fr.track_id)) for fr in face_refs]})
    return {"faces_found": sorted(p for p in face_person.values() if p is not None), "hands": out_hands,
            "n_faces": len(faces), "n_hands": len(hands), "pose_calls": pose_calls, "owner_ambiguous": ambiguous,
            "hands_hidden": len(comp.hand_truth()) - len(hand_truth)}


#: The tuning set's size (split 0 with the defaults): validation splits stay off its pairs and triples.
TUNE_PAIRS, TUNE_TRIPLES = 40, 20
#: ``split`` > 0 (a validation set): each distance is scaled by a factor drawn in this range, each
#: person's face raised by up to this many face widths, and the common face width drawn in
#: this range (px), so the set differs from the tuning set in placement as well as in pairs.
VALIDATE_DISTANCE_JITTER = (0.9, 1.1)
VALIDATE_RISE_FW = 0.3
VALIDATE_FACE_WIDTH_PX = (90.0, 110.0)


@dataclass(frozen=True)
class CompositeSpec:
    """One composite of a set, before its pixels: who, where (pure, cheap: :func:`composite_plan`)."""

    people: tuple[int, ...]  # person indices, left to right (hand on face: the face's, then the hand's owner)
    scenario: str  # "side_by_side" | "hand_on_face"
    distance_fw: float = 0.0  # horizontal distance between neighbouring faces (side by side)
    front: int = 1
    face_width_px: float | None = None  # None: people_composites.FACE_WIDTH_PX
    rise_fw: tuple[float, ...] | None = None
    hand: int = 0


def composite_plan(hands_per_person: Sequence[int], *, max_pairs: int, triples: int, seed: int,
                   split: int = 0) -> list[CompositeSpec]:
    """The composites of one set (``hands_per_person``: hands found on each person's photo).

    ``split`` 0 is the tuning set (the one docs/binding.md's session 4-6 rules were chosen on):
    the first ``max_pairs`` of the ordered pairs shuffled by ``seed``, at :data:`DISTANCES_FW`
    on one line, faces 100 px, plus a hand on the other's face, and ``triples`` triples.
    ``split`` k >= 1 is a disjoint set for validating a rule tuned on split 0: the pairs
    ``[k * max_pairs, (k + 1) * max_pairs)`` of the same shuffle (none of the default split 0's
    ``TUNE_PAIRS``, so ``max_pairs >= TUNE_PAIRS``), distances, heights and face size jittered
    (``VALIDATE_*``), and triples whose set of people no triple of the default split 0 has.  The
    people are the same photos: the sets share persons, never a composite.
    """
    from igate.errors import UserError  # noqa: PLC0415

    n_people = len(hands_per_person)
    rng = np.random.default_rng(seed)
    pairs = list(itertools.permutations(range(n_people), 2))
    rng.shuffle(pairs)
    idx = list(range(n_people))
    out: list[CompositeSpec] = []
    if split == 0:
        for a, b in pairs[:max_pairs]:
            for d in DISTANCES_FW:
                out.append(CompositeSpec((a, b), "side_by_side", d, front=int(rng.integers(0, 2))))
            for hand in range(hands_per_person[b]):
                out.append(CompositeSpec((a, b), "hand_on_face", hand=hand))
        for _ in range(triples):
            sel = tuple(int(i) for i in rng.choice(idx, size=3, replace=False))
            d = float(rng.choice([x for x in DISTANCES_FW if 1.5 <= x <= 4.5]))  # three people fit the canvas
            out.append(CompositeSpec(sel, "side_by_side", d, front=int(rng.integers(0, 3))))
        return out
    lo, hi = split * max_pairs, (split + 1) * max_pairs
    if hi > len(pairs):
        raise UserError(f"--split {split} with --pairs {max_pairs}: expected (split + 1) * pairs <= {len(pairs)} "
                        f"(the ordered pairs of {n_people} people)")
    if lo < TUNE_PAIRS:
        raise UserError(f"--split {split} with --pairs {max_pairs}: its pairs start at {lo}, inside the tuning set's "
                        f"first {TUNE_PAIRS}; expected split * pairs >= {TUNE_PAIRS}")
    tune = composite_plan(hands_per_person, max_pairs=TUNE_PAIRS, triples=TUNE_TRIPLES, seed=seed)
    used = {frozenset(c.people) for c in tune if len(c.people) == 3}
    rv = np.random.default_rng((seed, split))

    def fw() -> float:
        return float(rv.uniform(*VALIDATE_FACE_WIDTH_PX))

    def rise() -> float:
        return float(rv.uniform(-VALIDATE_RISE_FW, VALIDATE_RISE_FW))

    for a, b in pairs[lo:hi]:
        for d in DISTANCES_FW:
            dj = d * float(rv.uniform(*VALIDATE_DISTANCE_JITTER))
            front = int(rv.integers(0, 2))
            out.append(CompositeSpec((a, b), "side_by_side", dj, front=front, face_width_px=fw(), rise_fw=(0.0, rise())))
        for hand in range(hands_per_person[b]):
            out.append(CompositeSpec((a, b), "hand_on_face", hand=hand, face_width_px=fw()))
    tries = 0
    n = 0
    while n < triples:
        tries += 1
        if tries > 1000:
            raise UserError(f"--triples {triples}: expected at most as many triples as {n_people} people give "
                            f"beyond the tuning set's")
        sel = tuple(int(i) for i in rv.choice(idx, size=3, replace=False))
        if frozenset(sel) in used:
            continue
        used.add(frozenset(sel))
        d = float(rv.choice([x for x in DISTANCES_FW if 1.5 <= x <= 4.5])) * float(rv.uniform(*VALIDATE_DISTANCE_JITTER))
        front = int(rv.integers(0, 3))
        out.append(CompositeSpec(sel, "side_by_side", d, front=front, face_width_px=fw(), rise_fw=(0.0, rise(), rise())))
        n += 1
    return out


def build_composite(people: Sequence[Person], spec: CompositeSpec) -> Composite:
    """The pixels of ``spec``."""
    who = [people[i] for i in spec.people]
    kw = {} if spec.face_width_px is None else {"face_width_px": spec.face_width_px}
    if spec.scenario == "hand_on_face":
        return place_hand_on_face(who, hand=spec.hand, **kw)
    return place_side_by_side(who, distance_fw=spec.distance_fw, front=spec.front, rise_fw=spec.rise_fw, **kw)


def _composites(people: list[Person], *, max_pairs: int, triples: int, seed: int, split: int = 0) -> list[Composite]:
    """All composites of one set at once (memory: 2.7 MB each; the eval builds them one at a time)."""
    plan = composite_plan([len(p.wrists_px) for p in people], max_pairs=max_pairs, triples=triples, seed=seed, split=split)
    return [build_composite(people, c) for c in plan]


def summarize(outcomes: Sequence[HandOutcome], *, min_count: int) -> list[dict[str, Any]]:
    rows = []
    for name in bin_order():
        o = [x for x in outcomes if x.bin == name]
        byst = [x for x in o if x.owner != x.operator]
        own = [x for x in o if x.owner == x.operator]
        own_u = [x for x in own if x.unambiguous and x.operator_face_found]
        own_t = [x for x in own_u if x.unambiguous_truth]
        n_b = sum(x.bystander_to_operator for x in byst)
        refused: dict[str, int] = {}
        for x in own_u:
            if not x.operator_bound:
                refused[x.detail] = refused.get(x.detail, 0) + 1
        rows.append({
            "bin": name,
            "bystander_hands": len(byst),
            "bystander_bound_to_operator": n_b,
            "bystander_rate": (n_b / len(byst)) if byst else None,
            "operator_hands": len(own),
            "operator_bound_rate": (sum(x.operator_bound for x in own) / len(own)) if own else None,
            "operator_unambiguous_hands": len(own_u),
            "operator_unambiguous_bound_rate": (sum(x.operator_bound for x in own_u) / len(own_u)) if own_u else None,
            # why the unambiguous operator hands that were not bound were refused (binding detail)
            "operator_unambiguous_refused": dict(sorted(refused.items())),
            # unambiguous on the true faces too (no missed face's envelope holds the wrist)
            "operator_unambiguous_truth_hands": len(own_t),
            "operator_unambiguous_truth_bound_rate": (sum(x.operator_bound for x in own_t) / len(own_t)) if own_t else None,
            "min_count_met": len(byst) >= min_count and len(own) >= min_count,
        })
    return rows


def run_binding_eval(photo_dirs: Sequence[Path], *, out_dir: Path, cfg: Any, max_pairs: int = 40, triples: int = 20,
                     min_count: int = 20, seed: int = 0, use_pose: bool = True, split: int = 0) -> dict[str, Any]:
    """The whole evaluation: composites, detection, binding, table (Markdown + JSON) and plot."""
    from igate.errors import UserError  # noqa: PLC0415
    from igate.perception._mp import solutions  # noqa: PLC0415
    from igate.perception.faces import FaceDetector  # noqa: PLC0415
    from igate.perception.hands import HandDetector  # noqa: PLC0415
    from igate.perception.pose import PoseProbe, hidden_face_detector  # noqa: PLC0415

    paths = []
    for d in photo_dirs:
        d = Path(d)
        if not d.is_dir():
            raise UserError(f"{d}: expected a directory of photos (jpg, jpeg, png)")
        paths += [p for p in d.rglob("*") if p.suffix.lower() in (".jpg", ".jpeg", ".png")]
    if not paths:
        raise UserError(f"{', '.join(map(str, photo_dirs))}: expected photos (jpg, jpeg, png); found none")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    seg = solutions().selfie_segmentation.SelfieSegmentation(model_selection=0)
    with FaceDetector.from_config(cfg.perception) as fd, HandDetector(static_image_mode=True, max_num_hands=2) as hd1:
        people = load_people(paths, face_detector=fd, hand_detector=hd1, segmenter=seg)
    seg.close()
    if len(people) < 3:
        raise UserError(f"{', '.join(map(str, photo_dirs))}: expected photos of at least 3 people with a face and a hand; "
                        f"found {len(people)}")
    plan = composite_plan([len(p.wrists_px) for p in people], max_pairs=max_pairs, triples=triples, seed=seed,
                          split=split)
    outcomes: list[HandOutcome] = []
    timings: dict[str, list[float]] = {}
    n_pose = 0
    n_owner_ambiguous = 0
    n_hidden = 0
    dists: list[float] = []
    with FaceDetector.from_config(cfg.perception) as fd, HandDetector(static_image_mode=True, max_num_hands=4) as hd, \
            PoseProbe() as pp, hidden_face_detector() as hfd:
        for ci, spec in enumerate(plan):
            comp = build_composite(people, spec)  # one at a time: 2.7 MB each, 1100+ in a validation set
            dists.append(comp.distance_fw)
            r = bind_composite(comp, face_detector=fd, hand_detector=hd, pose_probe=pp if use_pose else None, cfg=cfg,
                               timings=timings, hidden_detector=hfd)
            n_pose += r["pose_calls"]
            n_owner_ambiguous += r["owner_ambiguous"]
            n_hidden += r["hands_hidden"]
            b = HAND_ON_FACE if comp.scenario == "hand_on_face" else distance_bin(comp.distance_fw)
            for op in range(len(comp.placements)):
                for h in r["hands"]:
                    outcomes.append(HandOutcome(composite=ci, bin=b, operator=op, owner=h["owner"],
                                                operator_face_found=op in r["faces_found"], bound_to=h["bound_to"],
                                                detail=h["detail"], unambiguous=h["unambiguous"],
                                                unambiguous_truth=h["unambiguous_truth"],
                                                face_cover=h["face_cover"], wrist_in_face=h["wrist_in_face"],
                                                faces_rel=tuple(map(tuple, h["faces_rel"]))))
    rows = summarize(outcomes, min_count=min_count)
    # Every bystander hand bound to an operator, named, so a failure can be looked at.
    leaks = [{"composite": o.composite, "bin": o.bin, "operator": people[plan[o.composite].people[o.operator]].name,
              "owner": people[plan[o.composite].people[o.owner]].name, "detail": o.detail,
              "distance_fw": round(dists[o.composite], 2)} for o in outcomes if o.bystander_to_operator]
    def med(v: list[float]) -> float | None:
        return float(np.median(v)) if v else None

    summary = {
        "people": len(people), "split": split, "seed": seed, "composites": len(plan), "hand_outcomes": len(outcomes), "min_count": min_count,
        "hands_owner_ambiguous": n_owner_ambiguous,
        "hands_hidden": n_hidden,
        "pose_calls": n_pose, "pose_enabled": bool(use_pose and cfg.binding.pose_enabled),
        "bind_ms_median": med(timings.get("bind_ms", [])), "bind_ms_p99": (float(np.percentile(timings["bind_ms"], 99))
                                                                              if timings.get("bind_ms") else None),
        "pose_ms_median": med(timings.get("pose_ms", [])),
        "bystander_bound_to_operator_total": sum(r["bystander_bound_to_operator"] for r in rows),
        "targets": {
            "zero_bystander_hands_bound_in_every_bin": all(r["bystander_bound_to_operator"] == 0 for r in rows),
            "operator_unambiguous_bound_ge_95pct": all(r["operator_unambiguous_bound_rate"] is None
                                                       or r["operator_unambiguous_bound_rate"] >= 0.95 for r in rows),
            "operator_unambiguous_truth_bound_ge_95pct": all(r["operator_unambiguous_truth_bound_rate"] is None
                                                             or r["operator_unambiguous_truth_bound_rate"] >= 0.95
                                                             for r in rows),
        },
        "bins": rows,
        "bystander_leaks": leaks,
        "config_binding": asdict(cfg.binding),
    }
    (out_dir / "binding_eval.json").write_text(json.dumps(summary, indent=2))
    # Every (hand, operator) outcome, one a line (no pixels): to re-score a threshold of a rule
    # that only refuses (e.g. binding.hand_over_face_*) without running the detectors again.
    with open(out_dir / "binding_outcomes.jsonl", "w") as fh:
        for o in outcomes:
            fh.write(json.dumps(asdict(o)) + "\n")
    (out_dir / "binding_eval.md").write_text(render_markdown(summary))
    _plot(rows, out_dir / "binding_eval.png")
    return summary


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.1f}%"


def render_markdown(s: dict[str, Any]) -> str:
    pose_ms = "–" if s["pose_ms_median"] is None else f"{s['pose_ms_median']:.1f}"
    bind_ms = "–" if s["bind_ms_median"] is None else f"{s['bind_ms_median']:.3f}"
    L = [
        "# Hand → person binding on composites of real photos",
        "",
        f"Set: split {s.get('split', 0)} (seed {s.get('seed', 0)}; "
        f"{'the tuning set' if not s.get('split') else 'a validation set disjoint from the tuning set'}).  "
        f"{s['people']} people, {s['composites']} composites, {s['hand_outcomes']} (hand, operator) outcomes; "
        f"Pose {'on' if s['pose_enabled'] else 'off'} ({s['pose_calls']} calls, median {pose_ms} ms); "
        f"binding median {bind_ms} ms per frame (excluding Pose).  Hands not scored because two people's "
        f"hands overlap (the detection about as near both wrists): {s.get('hands_owner_ambiguous', 0)}; "
        f"photo hands a person in front covers (not in the picture, so no detection's truth): {s.get('hands_hidden', 0)}.",
        "",
        "| distance between faces | bystander hands | bound to operator | operator hands | operator bound | "
        f"unambiguous | unambiguous bound | unambiguous on true faces | bound | n >= {s['min_count']} |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in s["bins"]:
        L.append(f"| {r['bin']} | {r['bystander_hands']} | {r['bystander_bound_to_operator']} "
                 f"({_pct(r['bystander_rate'])}) | {r['operator_hands']} | {_pct(r['operator_bound_rate'])} | "
                 f"{r['operator_unambiguous_hands']} | {_pct(r['operator_unambiguous_bound_rate'])} | "
                 f"{r.get('operator_unambiguous_truth_hands', '–')} | "
                 f"{_pct(r.get('operator_unambiguous_truth_bound_rate'))} | "
                 f"{'yes' if r['min_count_met'] else 'NO'} |")
    L += ["", "Why unambiguous operator hands were refused (binding detail, per bin):", ""]
    for r in s["bins"]:
        why = ", ".join(f"{k} {v}" for k, v in (r.get("operator_unambiguous_refused") or {}).items()) or "none"
        L.append(f"- {r['bin']}: {why}")
    t = s["targets"]
    L += ["", f"Targets: 0 bystander hands bound to the operator in every bin: "
              f"**{'met' if t['zero_bystander_hands_bound_in_every_bin'] else 'NOT met'}**; operator's own hand bound "
              f">= 95% where unambiguous: **{'met' if t['operator_unambiguous_bound_ge_95pct'] else 'NOT met'}** "
              f"(on the true faces: **{'met' if t.get('operator_unambiguous_truth_bound_ge_95pct') else 'NOT met'}**).",
              ""]
    return "\n".join(L)


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    names = [r["bin"] for r in rows]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(9, 4))
    val = lambda k: [np.nan if r[k] is None else 100 * r[k] for r in rows]  # noqa: E731
    ax.bar(x - 0.27, val("bystander_rate"), 0.27, label="bystander hand bound to operator", color="tab:red")
    ax.bar(x, val("operator_bound_rate"), 0.27, label="operator's hand bound (all)", color="tab:blue")
    ax.bar(x + 0.27, val("operator_unambiguous_bound_rate"), 0.27, label="operator's hand bound (unambiguous)",
           color="tab:green")
    ax.axhline(95, color="tab:green", ls=":", lw=1)
    ax.set_xticks(x, names, rotation=20, fontsize=8)
    ax.set_ylabel("% of hands")
    ax.set_ylim(0, 105)
    ax.set_title("Hand → person binding vs distance between people (real photo composites)")
    ax.legend(fontsize=7, loc="center right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
