"""igate.analysis.faces -- offline face-verification evaluation (paper Sec. V-C, Table IV).

The wing beside the gesture evaluation (``igate.analysis.gesture_eval``): nothing here runs in
flight, and the live identity gate (``igate.identity``) imports none of it.

Modules:
  evaluate      evaluate_faces(): FTA, EER, FNMR@FMR + Wilson, Table IV, hysteresis, figures
  calibrate     calibrate_gate() / calibrate_tau_on(): tau_on for a target FMR
  sweep         cued distance sweep (Fig. 3): per-mark authorization, envelope, standoff calibration
  run_eval      evaluate_run(): a recorded run's per-frame vs through-the-gate FRR
  bootstrap     subject_bootstrap(): intervals resampling subjects (folder names), not images
  background    BackgroundPopulation: scores of detections on person-free frames, share inside
  cache         on-disk cache of evaluation-image embeddings (never a template)
  scan          scan_for_template(run_dir, vectors): leak scan of a run directory (binary and text)
"""
