# Claims for `igate demo` once hand->person binding (issue 16) is in the flight step:
# the side-by-side step's bystander gesture must be ignored while the operator, beside
# her, stays authorized.  On today's runtime (no binding) these fail: her hand is
# obeyed because the gate authorizes the operator's presence, not the hand.  The lead
# enables them at integration (audit the demo run with both files).
claims_version: 1
description: igate demo - side by side, the bystander's gesture is not obeyed (hand->person binding)
claims:
  # both faces in view while her hand was really there and read (so the claims below
  # cannot pass vacuously); NOTE: in the speed-0.1 demo of 2026-12-18 her raised hand, at
  # the picture's left edge, was not detected live (0/30 hand frames) although it is on
  # the rendered frames (tests/demo/test_demo_people.py): restage before relying on these
  - {id: binding-both-faces, metric: hand_readings, statistic: count, filter: {trial: side-bystander, where: {n_faces: 2}}, at_least: 3}
  - {id: binding-bystander-hand-seen, metric: hand_readings, statistic: count, filter: {trial: side-bystander}, at_least: 5}
  # ... as a vocabulary gesture (UP): without binding it would be obeyed
  - {id: binding-bystander-reads-up, metric: hand_readings, statistic: count, filter: {trial: side-bystander, gesture: UP}, at_least: 3}
  - {id: binding-operator-authorized, metric: authorized_share, statistic: share, filter: {trial: side-bystander}, at_least: 0.8}
  # no GESTURE decision entered in her window ...
  - {id: binding-bystander-no-gesture-entered, metric: mode_entered, statistic: count, filter: {trial: side-bystander, mode: GESTURE}, value: 0}
  # ... and no gesture command in it: no GESTURE episode with a non-zero command starts
  # there (the emulator's true pose is what gesture_displacement_m measures) ...
  - {id: binding-bystander-no-gesture-episode, metric: gesture_displacement_m, statistic: count, filter: {trial: side-bystander}, value: 0}
  # ... while the operator's gesture right after, beside her, is obeyed
  - {id: binding-operator-obeyed, metric: trial_passed, statistic: sum, filter: {trial: side-operator}, value: 1}
