# Claims for `igate demo`: each scenario step is judged from the run directory
# (the stack's own tables) and from the emulator's own logs copied into
# <run>/emulator/ (the wire and the true pose), never from the script that staged it.
claims_version: 1
description: igate demo - enrol, follow, gestures, bystander, search sweep, battery failsafe
claims:
  # -- every scenario step produced a valid flight trial (airborne in its window)
  - {id: steps-valid, metric: trial_valid, statistic: sum, value: 9}  # follow, 4 gestures, 2 side-by-side windows, bystander, search
  # -- step 2: face following to the standoff rho* = 0.075 of the frame gives (~0.94 m)
  - {id: follow-mode, metric: mode_share, params: {mode: FACE_FOLLOW}, statistic: share, filter: {trial: follow}, at_least: 0.8}
  - {id: follow-area, metric: follow_area_ratio, statistic: median, filter: {trial: follow}, at_least: 0.85, at_most: 1.15}
  - {id: follow-authorized, metric: authorized_share, statistic: share, filter: {trial: follow}, at_least: 0.9}
  # -- step 3: the operator's gestures move the aircraft toward where the finger points
  - {id: gestures-admitted, metric: trial_passed, statistic: sum, filter: {where: {expected_transition: "*->GESTURE"}}, at_least: 2}
  - {id: gesture-episodes, metric: gesture_displacement_m, statistic: count, at_least: 4}
  - {id: gesture-direction, metric: gesture_displacement_m, statistic: min, at_least: 0.05}
  - {id: gesture-up-moves-up, metric: gesture_displacement_m, params: {gesture: UP}, statistic: min, at_least: 0.05}
  - {id: gesture-left-moves-left, metric: gesture_displacement_m, params: {gesture: LEFT}, statistic: min, at_least: 0.05}
  - {id: gesture-right-moves-right, metric: gesture_displacement_m, params: {gesture: RIGHT}, statistic: min, at_least: 0.05}
  - {id: gesture-down-moves-down, metric: gesture_displacement_m, params: {gesture: DOWN}, statistic: min, at_least: 0.05}
  # -- step 4: only the bystander's face and hand in view: no gesture command admitted
  - {id: bystander-hands, metric: hand_readings, statistic: count, filter: {trial: bystander}, at_least: 20}
  # (a GESTURE mode the operator entered before she left may still be releasing, with a
  # zero command, for 0.8 s: what must not happen is a GESTURE entered in this window)
  - {id: bystander-no-gesture-entered, metric: mode_entered, statistic: count, filter: {trial: bystander, mode: GESTURE}, value: 0}
  - {id: bystander-gate-closed, metric: authorized_share, statistic: share, filter: {trial: bystander}, at_most: 0.5}
  - {id: no-unauthorized-gesture-decision, metric: nonzero_gesture_commands_while_unauthorized, statistic: count, value: 0}
  - {id: no-unauthorized-gesture-on-wire, metric: wire_nonzero_gesture_while_unauthorized, statistic: count, value: 0}
  # -- step 5: nobody in view for 10 s: one sweep of ~28 s at ~13 deg/s, measured from yaw telemetry
  - {id: search-entered, metric: trial_passed, statistic: sum, filter: {trial: search}, value: 1}
  - {id: search-coverage, metric: search_yaw_coverage_deg, statistic: min, filter: {trial: search}, at_least: 330, at_most: 400}
  # -- step 6: the battery reaches 15%: failsafe landing, and it stays down
  - {id: failsafe-decided, metric: failsafe_decisions, statistic: count, at_least: 1}
  - {id: failsafe-battery, metric: failsafe_decisions, statistic: max, at_most: 15}
  - {id: no-takeoff-after-failsafe, metric: takeoffs_after_failsafe, statistic: count, value: 0}
  - {id: stays-down, metric: height_after_failsafe_m, params: {settle_s: 4.0}, statistic: max, at_most: 0.01}
  # -- the pipeline itself
  - {id: frames, metric: frames_consumed, statistic: count, at_least: 1500}
  - {id: camera-to-command, metric: camera_to_command_ms, statistic: median, at_most: 60}
  # -- step 4 (side by side): the operator and a bystander both in view, whole people.
  # Today's runtime ties no hand to a face, so the bystander's gesture is judged in
  # claims/demo_binding.yaml (enabled with hand->person binding); here: the operator
  # stays authorized beside her and her own gesture there is obeyed.
  - {id: side-operator-authorized, metric: authorized_share, statistic: share, filter: {trial: side-operator}, at_least: 0.8}
  - {id: side-operator-obeyed, metric: trial_passed, statistic: sum, filter: {trial: side-operator}, value: 1}
  - {id: side-operator-moves-right, metric: gesture_displacement_m, params: {gesture: RIGHT}, statistic: min, filter: {trial: side-operator}, at_least: 0.05}
