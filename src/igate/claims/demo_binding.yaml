# Claims for `igate demo` with hand->person binding (issue 16) in the flight step: the
# side-by-side step's bystander gesture must be ignored while the operator, beside her,
# stays authorized and is obeyed.  `igate demo` audits this file after demo.yaml.
claims_version: 1
description: igate demo - side by side, the bystander's gesture is not obeyed (hand->person binding)
claims:
  # both faces in view while her hand was really there and read (so the claims below
  # cannot pass vacuously)
  - {id: binding-both-faces, metric: face_ms, statistic: count, filter: {trial: side-bystander, where: {n_faces: 2}}, at_least: 3}
  - {id: binding-bystander-hand-seen, metric: hand_readings, statistic: count, filter: {trial: side-bystander}, at_least: 5}
  # ... as a vocabulary gesture (her open palm is CENTER, the hover command): without
  # binding it would be obeyed (GESTURE mode entered)
  - {id: binding-bystander-reads-center, metric: hand_readings, statistic: count, filter: {trial: side-bystander, gesture: CENTER}, at_least: 3}
  - {id: binding-operator-authorized, metric: authorized_share, statistic: share, filter: {trial: side-bystander}, at_least: 0.8}
  # no GESTURE decision entered in her window ...
  - {id: binding-bystander-no-gesture-entered, metric: mode_entered, statistic: count, filter: {trial: side-bystander, mode: GESTURE}, value: 0}
  # ... and no gesture command in it: no GESTURE episode with a non-zero command starts
  # there (the emulator's true pose is what gesture_displacement_m measures) ...
  - {id: binding-bystander-no-gesture-episode, metric: gesture_displacement_m, statistic: count, filter: {trial: side-bystander}, value: 0}
  # ... while the operator's gesture right after, beside her, is obeyed
  - {id: binding-operator-obeyed, metric: trial_passed, statistic: sum, filter: {trial: side-operator}, value: 1}
  # ... and over the whole run no gesture command came from a hand not bound to the operator
  - {id: binding-no-command-from-unbound-hands, metric: commands_from_unbound_hands, statistic: count, value: 0}
  # the bystander's hand was read as her own (not the operator's) while she gestured
  - {id: binding-bystander-readings-logged, metric: bystander_hand_readings, statistic: count, filter: {trial: side-bystander}, at_least: 3}
