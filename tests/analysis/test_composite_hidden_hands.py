"""``Composite.hand_truth(visible_only=True)``: a photo hand a person pasted in front covers is
not in the picture, so ``igate eval binding`` gives no detection to it (session 9: on validation
sets B and D a front person's raised hand was drawn over the hand of the person behind, 0.2 fw
apart, and matching gave the visible hand's detection to the hidden hand's owner).  Synthetic
masks, so the answer is known exactly.  ~0.01 s."""

from __future__ import annotations

import numpy as np

from igate.analysis.people_composites import Composite, Person, Placement, compose


def _person(name: str, *, wrist: tuple[float, float], body: tuple[int, int, int, int],
            points: tuple[tuple[float, float], ...] | None = None) -> Person:
    """A 200x200 photo whose mask is the rectangle ``body`` (x0, y0, x1, y1), face at (100, 40);
    ``points``: the hand's 21 landmarks (none: the hand is judged by its wrist)."""
    mask = np.zeros((200, 200), np.float32)
    x0, y0, x1, y1 = body
    mask[y0:y1, x0:x1] = 1.0
    return Person(name=name, image_bgr=np.full((200, 200, 3), 200, np.uint8), mask=mask, face_centre_px=(100.0, 40.0),
                  face_width_px=40.0, wrists_px=(wrist,), palms_px=(20.0,),
                  hand_points_px=() if points is None else (points,))


def _composite(front_offset_x: float) -> Composite:
    back = _person("back", wrist=(150.0, 120.0), body=(60, 0, 160, 200))
    front = _person("front", wrist=(50.0, 120.0), body=(40, 0, 140, 200))
    pls = [Placement(person=0, scale=1.0, offset_px=(0.0, 0.0)), Placement(person=1, scale=1.0, offset_px=(front_offset_x, 0.0))]
    return compose([back, front], pls, scenario="side_by_side", distance_fw=front_offset_x / 40.0, canvas_wh=(600, 300))


def test_a_hand_the_person_in_front_covers_is_not_in_the_truth() -> None:
    comp = _composite(60.0)  # the front body spans canvas x 100..200: it covers the back person's wrist at x 150
    assert [who for who, _, _ in comp.hand_truth()] == [0, 1]
    assert [who for who, _, _ in comp.hand_truth(visible_only=True)] == [1]
    # the pixels agree: the back person's wrist shows the front person's cut-out
    assert tuple(comp.image_bgr[120, 150]) == (200, 200, 200)


def test_a_hand_beside_the_person_in_front_stays() -> None:
    comp = _composite(200.0)  # the front body spans x 240..340: the back wrist at x 150 is in view
    assert [who for who, _, _ in comp.hand_truth(visible_only=True)] == [0, 1]


def test_the_front_persons_own_hands_are_never_hidden_by_the_people_behind() -> None:
    comp = _composite(60.0)
    _, (x, y), _ = comp.hand_truth(visible_only=True)[0]
    assert (x, y) == (110.0, 120.0)  # front wrist (50, 120) + offset 60, inside the back person's body: still visible


def test_a_hand_is_hidden_when_most_of_its_landmarks_are_covered() -> None:
    """Its wrist behind the front person's arm but palm and fingers above it: still in the
    picture (the detector finds it, its wrist guessed where it is hidden)."""
    up = tuple([(150.0, 120.0)] + [(150.0, 120.0 - 4.0 * k) for k in range(1, 21)])  # wrist, then 20 points up to y 40
    front = _person("front", wrist=(50.0, 120.0), body=(40, 100, 140, 200))  # covers canvas y >= 100 only
    for pts, hidden in ((up, False), (tuple((150.0, 120.0 + 2.0 * k) for k in range(21)), True)):
        back = _person("back", wrist=(150.0, 120.0), body=(60, 0, 160, 200), points=pts)
        pls = [Placement(person=0, scale=1.0, offset_px=(0.0, 0.0)), Placement(person=1, scale=1.0, offset_px=(60.0, 0.0))]
        comp = compose([back, front], pls, scenario="side_by_side", distance_fw=1.5, canvas_wh=(600, 300))
        assert comp.hand_cover(1, 0) == 0.0  # the front person's own hand: nobody in front of her
        assert (comp.hand_cover(0, 0) > 0.5) is hidden
        assert [who for who, _, _ in comp.hand_truth(visible_only=True)] == ([1] if hidden else [0, 1])
