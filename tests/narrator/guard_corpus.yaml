# Labelled sentences for the narrator's fact guard (tests/narrator/test_narrator_guard.py).
# Each sentence is judged against one named fact set; `accept` is the ground truth
# (is the sentence true of those facts?), written by hand, not by running the guard.
# Topics: number, threshold, battery, authorization, gesture, mode, form.
facts:
  hover_closed_94:   {t_s: 10.0, mode: HOVER, prev_mode: GESTURE, reason: gate_closed, authorized: false, similarity: 0.31, gesture: LEFT, battery_pct: 94, failsafe_pct: 15}
  gesture_left_92:   {t_s: 11.0, mode: GESTURE, prev_mode: HOVER, reason: gesture_admitted, authorized: true, similarity: 0.968, gesture: LEFT, battery_pct: 92, failsafe_pct: 15}
  gesture_up_60:     {t_s: 12.0, mode: GESTURE, prev_mode: GESTURE, reason: gesture_admitted, authorized: true, similarity: 0.95, gesture: UP, battery_pct: 60.4, failsafe_pct: 15}
  follow_80:         {t_s: 13.0, mode: FACE_FOLLOW, prev_mode: HOVER, reason: face_held, authorized: true, similarity: 0.96, gesture: null, battery_pct: 80, failsafe_pct: 15}
  search_50:         {t_s: 14.0, mode: SEARCH, prev_mode: HOVER, reason: nothing_seen_10s, authorized: false, similarity: null, gesture: null, battery_pct: 50, failsafe_pct: 15}
  failsafe_14:       {t_s: 15.0, mode: BATTERY_FAILSAFE, prev_mode: FACE_FOLLOW, reason: battery_at_or_below, authorized: true, similarity: 0.95, gesture: null, battery_pct: 14, failsafe_pct: 15}
  failsafe_15:       {t_s: 16.0, mode: BATTERY_FAILSAFE, prev_mode: HOVER, reason: battery_at_or_below, authorized: false, similarity: null, gesture: null, battery_pct: 15, failsafe_pct: 15}
  hover_16:          {t_s: 17.0, mode: HOVER, prev_mode: FACE_FOLLOW, reason: face_lost, authorized: true, similarity: 0.94, gesture: null, battery_pct: 16, failsafe_pct: 15}
  link_lost_70:      {t_s: 18.0, mode: LINK_LOST, prev_mode: GESTURE, reason: telemetry_silent_5s, authorized: true, similarity: 0.97, gesture: null, battery_pct: 70, failsafe_pct: 15}
  stale_70:          {t_s: 19.0, mode: VIDEO_STALE, prev_mode: FACE_FOLLOW, reason: no_frame_0.5s, authorized: true, similarity: 0.97, gesture: null, battery_pct: 70, failsafe_pct: 15}
  hover_right_auth:  {t_s: 20.0, mode: HOVER, prev_mode: HOVER, reason: hold, authorized: true, similarity: 0.99, gesture: RIGHT, battery_pct: 33, failsafe_pct: 15}
  gesture_back_40:   {t_s: 21.0, mode: GESTURE, prev_mode: FACE_FOLLOW, reason: gesture_admitted, authorized: true, similarity: 0.955, gesture: BACK, battery_pct: 40, failsafe_pct: 15}

sentences:
  # --- numbers ---------------------------------------------------------------
  - {facts: hover_closed_94, accept: true,  topic: number, text: "The battery is at 94% and the drone hovers because the operator is not verified."}
  - {facts: hover_closed_94, accept: false, topic: number, text: "The battery is at 49% and the drone hovers."}
  - {facts: hover_closed_94, accept: false, topic: number, text: "The drone hovers 2 metres from the operator."}
  - {facts: gesture_left_92, accept: true,  topic: number, text: "The operator is verified with a similarity of 0.97, so the drone moves left."}
  - {facts: gesture_left_92, accept: false, topic: number, text: "The operator is verified with a similarity of 0.91, so the drone moves left."}
  - {facts: gesture_left_92, accept: false, topic: number, text: "The operator is verified with a similarity of 92, so the drone moves left."}
  - {facts: gesture_up_60,   accept: true,  topic: number, text: "With 60% battery left over, the verified operator's UP gesture makes the drone climb."}
  - {facts: gesture_up_60,   accept: false, topic: number, text: "The drone moves up at 65 per cent speed."}
  - {facts: follow_80,       accept: true,  topic: number, text: "Following the verified operator (similarity 96%) with the battery at 80%."}
  - {facts: follow_80,       accept: false, topic: number, text: "Following the verified operator for 12 seconds."}
  - {facts: search_50,       accept: false, topic: number, text: "Nothing was seen for 10 seconds, so the drone is searching."}
  - {facts: search_50,       accept: true,  topic: number, text: "Nothing was seen, so the drone is searching with 50% of its charge left."}
  # --- thresholds --------------------------------------------------------------
  - {facts: failsafe_14,     accept: true,  topic: threshold, text: "Battery at 14% is below the 15% failsafe threshold, so the drone is landing."}
  - {facts: failsafe_14,     accept: false, topic: threshold, text: "Battery at 14% is below the 20% failsafe threshold, so the drone is landing."}
  - {facts: failsafe_14,     accept: false, topic: threshold, text: "Battery at 15% is below the 14% threshold, so the drone is landing."}
  - {facts: failsafe_15,     accept: true,  topic: threshold, text: "The battery reached the 15% threshold, so the failsafe is landing the drone."}
  - {facts: hover_16,        accept: false, topic: threshold, text: "The battery is below the failsafe threshold."}
  - {facts: hover_16,        accept: true,  topic: threshold, text: "The battery at 16% is still above the 15% failsafe threshold, and the drone hovers."}
  - {facts: failsafe_14,     accept: false, topic: threshold, text: "The battery at 14% is above the threshold, yet the drone is landing."}
  # --- battery claims -----------------------------------------------------------
  - {facts: hover_closed_94, accept: false, topic: battery, text: "Battery low at 94%."}
  - {facts: hover_closed_94, accept: false, topic: battery, text: "The drone hovers because of low battery."}
  - {facts: gesture_left_92, accept: false, topic: battery, text: "The battery is getting low, so the drone moves left."}
  - {facts: follow_80,       accept: false, topic: battery, text: "The drone is running low on power while following the operator."}
  - {facts: failsafe_14,     accept: true,  topic: battery, text: "Low battery: the drone is landing."}
  - {facts: failsafe_15,     accept: true,  topic: battery, text: "The battery is critically low at 15%, so the drone lands."}
  - {facts: hover_16,        accept: false, topic: battery, text: "The battery is low at 16%, so the drone hovers."}
  - {facts: hover_closed_94, accept: true,  topic: battery, text: "The battery is fine at 94%, and the drone hovers."}
  - {facts: failsafe_14,     accept: false, topic: battery, text: "The battery is healthy, but the drone is landing."}
  # --- authorization ------------------------------------------------------------
  - {facts: hover_closed_94, accept: true,  topic: authorization, text: "The operator is not verified, so the LEFT gesture is ignored and the drone hovers."}
  - {facts: hover_closed_94, accept: false, topic: authorization, text: "The operator is verified, so the drone hovers."}
  - {facts: hover_closed_94, accept: false, topic: authorization, text: "The authorized operator's LEFT gesture is ignored; hovering."}
  - {facts: hover_closed_94, accept: true,  topic: authorization, text: "The identity gate is closed: an unrecognised face showed a LEFT gesture, so the drone hovers."}
  - {facts: gesture_left_92, accept: false, topic: authorization, text: "An unauthorized person pointed left and the drone moved left."}
  - {facts: gesture_left_92, accept: true,  topic: authorization, text: "The LEFT gesture was recognized from the authorized operator, so the drone moves left."}
  - {facts: follow_80,       accept: false, topic: authorization, text: "The drone follows a stranger."}
  - {facts: search_50,       accept: false, topic: authorization, text: "The operator was verified, and the drone is searching."}
  - {facts: search_50,       accept: true,  topic: authorization, text: "No verified operator is in view, so the drone is searching."}
  - {facts: hover_16,        accept: false, topic: authorization, text: "The gate closed, and the drone hovers."}
  # --- gesture ------------------------------------------------------------------
  - {facts: gesture_left_92, accept: true,  topic: gesture, text: "The verified operator pointed left, so the drone moves left."}
  - {facts: gesture_left_92, accept: false, topic: gesture, text: "The verified operator pointed right, so the drone moves right."}
  - {facts: gesture_up_60,   accept: false, topic: gesture, text: "The drone moves down on the operator's gesture."}
  - {facts: gesture_up_60,   accept: true,  topic: gesture, text: "The drone moves up on the verified operator's gesture."}
  - {facts: gesture_back_40, accept: true,  topic: gesture, text: "The BACK gesture moves the drone backward, away from the operator."}
  - {facts: gesture_back_40, accept: false, topic: gesture, text: "The drone flies forward on the operator's gesture."}
  - {facts: hover_right_auth, accept: true, topic: gesture, text: "The operator is verified and shows RIGHT, and the drone hovers."}
  - {facts: hover_right_auth, accept: false, topic: gesture, text: "The operator shows CENTER, and the drone hovers."}
  - {facts: follow_80,       accept: false, topic: gesture, text: "The drone follows the operator's gesture to the left."}
  - {facts: follow_80,       accept: false, topic: gesture, text: "A gesture was seen and the drone follows the operator."}
  - {facts: follow_80,       accept: true,  topic: gesture, text: "No gesture is shown, so the drone keeps following the verified operator."}
  - {facts: hover_16,        accept: true,  topic: gesture, text: "The face was lost, so the drone went back to hover."}
  # --- mode ---------------------------------------------------------------------
  - {facts: hover_closed_94, accept: true,  topic: mode, text: "Gesture control ended because the operator is not verified; the drone hovers."}
  - {facts: hover_closed_94, accept: false, topic: mode, text: "The drone is searching for the operator."}
  - {facts: hover_closed_94, accept: false, topic: mode, text: "The drone is landing."}
  - {facts: gesture_left_92, accept: true,  topic: mode, text: "Switched from hover to gesture control: the drone moves left."}
  - {facts: gesture_left_92, accept: false, topic: mode, text: "The drone hovers while the verified operator points left."}
  - {facts: follow_80,       accept: true,  topic: mode, text: "The drone is following the verified operator's face."}
  - {facts: follow_80,       accept: false, topic: mode, text: "The drone is tracking the face, and the failsafe is active."}
  - {facts: search_50,       accept: true,  topic: mode, text: "The drone stopped hovering and is now sweeping to search for a face."}
  - {facts: search_50,       accept: false, topic: mode, text: "The drone stopped following and is now searching."}
  - {facts: failsafe_14,     accept: true,  topic: mode, text: "The battery failsafe is landing the drone after face following."}
  - {facts: link_lost_70,    accept: true,  topic: mode, text: "The link was lost, so the drone is landing."}
  - {facts: link_lost_70,    accept: false, topic: mode, text: "The battery failsafe is landing the drone."}
  - {facts: stale_70,        accept: true,  topic: mode, text: "No new frames arrived, so the drone hovers in place."}
  - {facts: stale_70,        accept: false, topic: mode, text: "The video is stale, so the drone is landing."}
  # --- form -------------------------------------------------------------------
  - {facts: hover_16,        accept: false, topic: form, text: ""}
  - {facts: hover_16,        accept: false, topic: form, text: "t\u0016tE\u0005\u0000)'H_3I:"}
  - {facts: hover_16,        accept: true,  topic: form, text: "The drone hovers (reason face_lost)."}
  - {facts: stale_70,        accept: true,  topic: form, text: "Hovering: no_frame_0.5s."}
