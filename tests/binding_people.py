"""Real people for the binding tests: photos cut out as ``igate eval binding`` does, with the
detectors the evaluation binds them with (shared by the composite tests of each rule)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import pytest

from igate.config import Config


@contextmanager
def people_and_detectors(photos: Sequence[Any], cfg: Config) -> Iterator[tuple[list, Any, Any, Any, Any]]:
    """(people, face detector, hidden-face detector, 4-hand detector, Pose probe), closed on exit."""
    from igate.analysis.people_composites import load_people
    from igate.perception._mp import solutions
    from igate.perception.faces import FaceDetector
    from igate.perception.hands import HandDetector
    from igate.perception.pose import PoseProbe, hidden_face_detector

    seg = solutions().selfie_segmentation.SelfieSegmentation(model_selection=0)
    with FaceDetector.from_config(cfg.perception) as fd, hidden_face_detector() as hfd, \
            HandDetector(static_image_mode=True, max_num_hands=2) as hd2, \
            HandDetector(static_image_mode=True, max_num_hands=4) as hd4, PoseProbe() as pp:
        people = [load_people([p], face_detector=fd, hand_detector=hd2, segmenter=seg)[0] for p in photos]
        seg.close()
        yield people, fd, hfd, hd4, pp


def composite_binder(people_and_dets: tuple, spec: Any, cfg: Config, *, fields: Sequence[str] = ("owner", "bound_to")):
    """``bind(binding_section)`` -> (faces found, one tuple of ``fields`` per hand): ``igate eval
    binding``'s outcome of the composite ``spec`` (a :class:`igate.analysis.binding_eval.CompositeSpec`)
    of those people, under that rule."""
    from dataclasses import replace

    from igate.analysis.binding_eval import bind_composite, build_composite

    people, fd, hfd, hd4, pp = people_and_dets
    comp = build_composite(people, spec)

    def bind(binding_section: Any) -> tuple[list, list[tuple]]:
        r = bind_composite(comp, face_detector=fd, hand_detector=hd4, pose_probe=pp,
                           cfg=replace(cfg, binding=binding_section), hidden_detector=hfd)
        return r["faces_found"], [tuple(h[f] for f in fields) for h in r["hands"]]

    return bind


def people_fixture(*photos: tuple[str, ...], cfg: Config | None = None):
    """A module-scoped fixture: :func:`people_and_detectors` of these shared-data photos (each a
    path under ``../shared/data`` as parts)."""
    from shared_testdata import data_path

    @pytest.fixture(scope="module")
    def real():
        with people_and_detectors([data_path(*p) for p in photos], cfg or Config()) as got:
            yield got

    return real
