# Claims for the two golden run directories in tests/analysis/golden/rundirs/
# (golden_rule and golden_svm).  Every value was computed by hand from the row
# patterns in tests/analysis/golden/make_golden.py, not by the code under test.
#   igate audit golden tests/analysis/golden/rundirs/golden_rule tests/analysis/golden/rundirs/golden_svm
claims_version: 1
description: Golden runs (rule + svm); hand-computed figures for every registry metric.
claims:
  # ---- latency (golden_rule: c2c = 10 + k ms, frame age = 2 + k%5 ms, k = 0..20)
  - {id: rule-c2c-median, metric: camera_to_command_ms, statistic: median, filter: {run: golden_rule}, value: 20.0, tolerance: {abs: 1.0e-6}}
  - {id: rule-c2c-p95, metric: camera_to_command_ms, statistic: p95, filter: {run: golden_rule}, value: 29.0, tolerance: {abs: 1.0e-6}}
  - {id: rule-c2c-window, metric: camera_to_command_ms, statistic: median, filter: {run: golden_rule, window: [4.0, 4.45]}, value: 12.0, tolerance: {abs: 1.0e-6}}
  - {id: rule-frame-age-median, metric: frame_age_ms, statistic: median, filter: {run: golden_rule}, value: 4.0, tolerance: {abs: 1.0e-6}}
  - {id: rule-frame-age-p95, metric: frame_age_ms, statistic: p95, filter: {run: golden_rule}, value: 6.0, tolerance: {abs: 1.0e-6}}
  - {id: rule-frame-age-mean, metric: frame_age_ms, statistic: mean, filter: {run: golden_rule}, value: 3.9047619048, tolerance: {abs: 1.0e-6}}
  - {id: rule-frame-age-gesture, metric: frame_age_ms, statistic: median, filter: {run: golden_rule, mode: GESTURE}, value: 4.5, tolerance: {abs: 1.0e-6}}
  - {id: rule-transmit-wait-median, metric: transmit_wait_ms, statistic: median, filter: {run: golden_rule}, value: 2.0, tolerance: {abs: 1.0e-6}}
  - {id: rule-transmit-wait-p95, metric: transmit_wait_ms, statistic: p95, filter: {run: golden_rule}, value: 3.0, tolerance: {abs: 1.0e-6}}
  - {id: rule-rc-jitter-median, metric: rc_jitter_ms, statistic: median, filter: {run: golden_rule}, value: 1.5, tolerance: {abs: 1.0e-6}}
  - {id: rule-rc-jitter-airborne, metric: rc_jitter_ms, statistic: count, filter: {run: golden_rule, airborne: true}, value: 60}
  - {id: rule-decode-median, metric: decode_ms, statistic: median, filter: {run: golden_rule}, value: 1.0}
  # ---- stage costs, conditioned on execution
  - {id: rule-hand-median, metric: hand_ms, statistic: median, filter: {run: golden_rule}, value: 30.0}
  - {id: rule-hand-p95, metric: hand_ms, statistic: p95, filter: {run: golden_rule}, value: 39.0}
  - {id: rule-hand-samples, metric: hand_ms, statistic: count, filter: {run: golden_rule}, value: 11}
  - {id: rule-face-p95, metric: face_ms, statistic: p95, filter: {run: golden_rule}, value: 14.75}
  - {id: rule-face-samples, metric: face_ms, statistic: count, filter: {run: golden_rule}, value: 6}
  - {id: rule-rule-mean, metric: rule_ms, statistic: mean, filter: {run: golden_rule}, value: 0.08, tolerance: {abs: 1.0e-9}}
  - {id: rule-svm-none, metric: svm_ms, statistic: count, filter: {run: golden_rule}, value: 0}
  - {id: svm-svm-mean, metric: svm_ms, statistic: mean, filter: {run: golden_svm}, value: 0.86, tolerance: {abs: 1.0e-9}}
  - {id: rule-embed-median, metric: embed_ms, statistic: median, filter: {run: golden_rule}, value: 115.0}
  - {id: rule-detection-age-median, metric: detection_age_ms, statistic: median, filter: {run: golden_rule}, value: 65.0}
  # ---- identity
  - {id: rule-similarity-median, metric: similarity, statistic: median, filter: {run: golden_rule}, value: 0.935, tolerance: {abs: 1.0e-9}}
  - {id: rule-authorized-share, metric: authorized_share, statistic: share, filter: {run: golden_rule}, value: 0.7619047619, tolerance: {abs: 1.0e-9}}
  - {id: rule-authorized-follow, metric: authorized_share, statistic: share, filter: {run: golden_rule, mode: FACE_FOLLOW}, value: 1.0}
  - {id: svm-authorized-share, metric: authorized_share, statistic: share, filter: {run: golden_svm}, value: 0.9166666667, tolerance: {abs: 1.0e-9}}
  # ---- stream
  - {id: rule-frames, metric: frames_consumed, statistic: count, filter: {run: golden_rule}, value: 21}
  - {id: rule-stream-fps, metric: stream_fps, statistic: value, filter: {run: golden_rule}, value: 11.5, tolerance: {abs: 1.0e-9}}
  - {id: rule-consumed-fps, metric: consumed_fps, statistic: value, filter: {run: golden_rule}, value: 10.0, tolerance: {abs: 1.0e-9}}
  - {id: svm-stream-fps, metric: stream_fps, statistic: value, filter: {run: golden_svm}, value: 5.4545454545, tolerance: {abs: 1.0e-9}}
  - {id: pooled-stream-fps-median, metric: stream_fps, statistic: median, value: 8.4772727273, tolerance: {abs: 1.0e-9}}
  - {id: pooled-reconnects, metric: video_reconnects, statistic: sum, value: 2}
  - {id: pooled-fps-battery-r, metric: fps_battery_r, statistic: value, params: {window_s: 1.0}, value: 0.9839080053, tolerance: {abs: 1.0e-9},
     note: "points (11,86) (12,85) (5,17) (6,16): r = 413 / sqrt(37 * 4762)"}
  # ---- battery and failsafe
  - {id: rule-battery-min, metric: battery_pct, statistic: min, filter: {run: golden_rule}, value: 80}
  - {id: rule-battery-drop, metric: battery_drop_pct, statistic: value, filter: {run: golden_rule}, value: 10}
  - {id: svm-failsafe-decisions, metric: failsafe_decisions, statistic: count, filter: {run: golden_svm}, value: 5}
  - {id: svm-failsafe-battery, metric: failsafe_decisions, statistic: max, filter: {run: golden_svm}, at_most: 15}
  - {id: pooled-takeoffs-after-failsafe, metric: takeoffs_after_failsafe, statistic: count, value: 0}
  - {id: pooled-unauthorized-gesture, metric: nonzero_gesture_commands_while_unauthorized, statistic: count, value: 0}
  # ---- modes and search
  - {id: rule-search-share, metric: mode_share, statistic: share, params: {mode: SEARCH}, filter: {run: golden_rule}, value: 0.4347826087, tolerance: {abs: 1.0e-9}}
  - {id: rule-mode-entries, metric: mode_entered, statistic: count, filter: {run: golden_rule}, value: 6}
  - {id: rule-follow-entries, metric: mode_entered, statistic: count, filter: {run: golden_rule, mode: FACE_FOLLOW}, value: 2}
  - {id: svm-mode-entries, metric: mode_entered, statistic: count, filter: {run: golden_svm}, value: 5}
  - {id: rule-search-coverage, metric: search_yaw_coverage_deg, statistic: value, filter: {run: golden_rule}, value: 90.0, tolerance: {abs: 1.0e-9}}
  - {id: pooled-search-coverage-median, metric: search_yaw_coverage_deg, statistic: median, value: 65.0, tolerance: {abs: 1.0e-9}}
  - {id: pooled-search-coverage-range, metric: search_yaw_coverage_deg, statistic: min, at_least: 30, at_most: 100}
  # ---- hands
  - {id: rule-hand-readings, metric: hand_readings, statistic: count, filter: {run: golden_rule}, value: 7}
  - {id: rule-hand-readings-up, metric: hand_readings, statistic: count, filter: {run: golden_rule, gesture: UP}, value: 3}
  - {id: rule-hand-readings-t2, metric: hand_readings, statistic: count, filter: {run: golden_rule, trial: T2}, value: 6}
  # ---- narrator
  - {id: pooled-narrator-calls, metric: narrator_calls, statistic: count, value: 5}
  - {id: pooled-narrator-timeouts, metric: narrator_timeouts, statistic: count, value: 1}
  - {id: pooled-narrator-guard, metric: narrator_guard_rejections, statistic: count, value: 1}
  - {id: pooled-narrator-latency, metric: narrator_latency_ms, statistic: mean, value: 1100.0, tolerance: {abs: 1.0e-9}}
  # ---- trials
  - {id: rule-trials-valid, metric: trial_valid, statistic: sum, filter: {run: golden_rule}, value: 5}
  - {id: rule-trials-passed, metric: trial_passed, statistic: sum, filter: {run: golden_rule}, value: 3}
  - {id: rule-trials-pass-share, metric: trial_passed, statistic: share, filter: {run: golden_rule}, value: 0.75}
  - {id: rule-trial-t4-excluded, metric: trial_valid, statistic: value, filter: {run: golden_rule, trial: T4}, value: 0}
  - {id: pooled-trials-valid, metric: trial_valid, statistic: sum, value: 7}
  - {id: pooled-trials-passed, metric: trial_passed, statistic: sum, value: 4}
  - {id: pooled-flight-trials-evaluated, metric: trial_passed, statistic: count, filter: {where: {kind: flight}}, value: 5}
  - {id: rule-airborne, metric: airborne_s, statistic: value, filter: {run: golden_rule}, value: 6.0, tolerance: {abs: 1.0e-9}}
  - {id: svm-airborne, metric: airborne_s, statistic: value, filter: {run: golden_svm}, value: 4.3, tolerance: {abs: 1.0e-9}}
