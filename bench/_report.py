"""The Markdown table of a combined benchmark result (``python -m bench``)."""

from __future__ import annotations

from typing import Any

PAPER_HOST = "Intel i7-9750H (paper)"


def _g(d: Any, path: str) -> Any:
    cur = d
    for k in path.split("."):
        if not isinstance(cur, dict) or k not in cur:
            return None
        cur = cur[k]
    return cur


def _f(v: Any, nd: int = 1) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "**no**"
    if isinstance(v, float):
        if abs(v) < 0.1 and v != 0:
            return f"{v:.3f}"
        return f"{v:.{nd}f}"
    return str(v)


def _met(v: Any, lim: float, *, le: bool = True) -> str:
    if v is None:
        return "–"
    ok = v <= lim if le else v >= lim
    return "met" if ok else "**missed**"


GRAPH_LABELS = (("stock", "stock MediaPipe graph"), ("igate_seq", "igate graph, sequential branches"),
                ("igate", "igate graph, parallel branches (deployed)"))


def _load1(v: Any) -> str:
    """The 1-minute load average of a /proc/loadavg triple (strings or floats)."""
    try:
        return f"{float(v[0]):.2f}"
    except (TypeError, ValueError, IndexError):
        return "–"


def _ratio(r: dict[str, Any]) -> str:
    return f"{_f(r.get('ratio_two_over_one'), 2)} ({'met' if r.get('ratio_le_1.15') else '**missed**'})"


def _graph_rows(by_graph: dict[str, Any], cells: Any) -> list[str]:
    """One table row per hand graph present in ``by_graph``: its label, then ``cells(figures)``."""
    return [f"| {label} | " + " | ".join(cells(by_graph[key])) + " |"
            for key, label in GRAPH_LABELS if by_graph.get(key)]


def _hands_section(hb: dict[str, Any], eh: dict[str, Any]) -> list[str]:
    """Issue 16's hand figures: two hands in view against one, the binding's own cost."""
    L: list[str] = []
    ht = hb.get("hands_targets") or {}
    et = eh.get("targets") or {}
    if not (ht or et or hb.get("binding")):
        return L
    L += ["## Two hands in view, and the binding (bench/binding.py, bench/e2e_hands.py; issue 16)", "",
          "Targets at `perception.max_num_hands = 2`: with two hands in view, camera-to-command <= hand model "
          "+ decode + 3 ms and <= 1.15x the one-hand figure of the same run; binding <= 0.5 ms per frame. "
          "Hand model = `HandLandmarkCpu` alone on an ROI (the floor), measured interleaved in the same run.", ""]
    if ht:
        L += [f"Hand stage alone (bench/binding.py, interleaved frame by frame): floor "
              f"{_f(ht.get('floor_hand_model_median_ms'), 2)} ms, decode {_f(ht.get('decode_median_ms'), 2)} ms.", "",
              "| graph | one hand in view, median ms | two hands, median ms | two / one | two − floor, ms "
              "| worker CPU ms | busiest thread ms | run-queue wait ms |", "|---|---|---|---|---|---|---|---|"]
        L += _graph_rows(ht, lambda r: [_f(r.get("median_one_in_view_ms"), 2), _f(r.get("median_two_in_view_ms"), 2),
                                        _ratio(r), _f(r.get("two_in_view_minus_floor_ms"), 2),
                                        _f(r.get("two_in_view_worker_cpu_ms"), 2),
                                        _f(r.get("two_in_view_busiest_thread_cpu_ms"), 2),
                                        _f(r.get("two_in_view_runqueue_wait_ms"), 2)])
        L.append("")
    if et:
        fl = _g(et, "floor_hand_model.median_ms")
        L += [f"In the loop (bench/e2e_hands.py: `run_fly` on the emulator, {eh.get('rounds')} rounds x "
              f"{eh.get('window_s')} s per condition, on the ground; load average "
              f"{_load1(eh.get('loadavg_before'))} -> {_load1(eh.get('loadavg_after'))}); camera-to-command on hand frames, floor {_f(fl, 2)} ms.", "",
              "| graph | c2c one hand, median ms | c2c two hands | two / one (<= 1.15) | bound: floor + decode + 3 ms "
              "| two hands within the bound |", "|---|---|---|---|---|---|"]
        L += _graph_rows(et, lambda r: [_f(r.get("c2c_one_median_ms"), 2), _f(r.get("c2c_two_median_ms"), 2), _ratio(r),
                                        _f(r.get("bound_floor_plus_decode_plus_3ms"), 2),
                                        "met" if r.get("c2c_two_le_bound") else "**missed**"])
        L.append("")
        ga = et.get("igate_graph_alone") or {}
        if ga.get("ratio_two_over_one") is not None:
            L += [f"The igate graph alone after the session (nothing else of the loop running, the scene's frames "
                  f"after H.264): one hand {_f(_g(ga, 'one_hand.median_ms'), 2)} ms, two hands "
                  f"{_f(_g(ga, 'two_hands.median_ms'), 2)} ms, two / one {_f(ga.get('ratio_two_over_one'), 3)}: "
                  f"the loop's excess over this is the cost of sharing two cores with the rest of the loop.", ""]
    bd = hb.get("binding") or {}
    if bd:
        L += [f"Binding on {bd.get('composites')} real-photo composites ({_f(bd.get('mean_faces'), 2)} faces, "
              f"{_f(bd.get('mean_hands'), 2)} hands on average), median ms per frame: geometry "
              f"{_f(_g(bd, 'bind_geometry.median_ms'), 3)}, temporal {_f(_g(bd, 'bind_temporal.median_ms'), 3)}, "
              f"with the body evidence {_f(_g(bd, 'bind_with_evidence.median_ms'), 3)} "
              f"(target <= 0.5: {'met' if bd.get('target_bind_le_0.5ms') else '**missed**'}); track update "
              f"{_f(_g(bd, 'track_update_faces_and_hands.median_ms'), 3)}; Pose per region "
              f"{_f(_g(bd, 'pose_per_region.median_ms'))}, face re-check per region "
              f"{_f(_g(bd, 'face_recheck_per_region.median_ms'))} (both only for hands not yet bound).", ""]
    return L


def render(c: dict[str, Any], *, json_name: str) -> str:
    b = {k: v.get("result") for k, v in c["benches"].items()}
    e2e = b.get("e2e") or {}
    dflt = _g(e2e, "conditions.gil_default") or {}
    short = _g(e2e, "conditions.gil_short") or {}
    lite = _g(e2e, "conditions.hands_lite") or {}
    st = _g(b.get("stages"), "stages") or {}
    sl = b.get("stream_latency") or {}
    peer = b.get("peer") or {}
    svm = b.get("svm_predict") or {}
    h = c["host"]
    L: list[str] = []
    L += [f"# IGate benchmarks — {h['hostname']}, {c['started_utc']}" + (" (quick smoke run)" if c.get("quick") else ""), ""]
    L += [f"Host: {h['cpu']} ({h['cpus']} logical CPUs), Python {h['python']}. "
          f"Load average (1/5/15 min) before {', '.join(f'{x:.2f}' for x in c['loadavg_before'])}, "
          f"after {', '.join(f'{x:.2f}' for x in c['loadavg_after'])} — the machine was shared with other work, "
          f"so figures are noisy. Raw figures: `{json_name}`. Total {c['total_s']:.0f} s.", ""]
    exits = {k: v["exit"] for k, v in c["benches"].items()}
    if any(v != 0 for v in exits.values()):
        L += [f"**Benchmarks that did not finish cleanly:** {', '.join(f'{k} ({v})' for k, v in exits.items() if v != 0)}", ""]
    L += ["Medians and ratios are from one run; side-by-side figures were measured in the same process run "
          "(interleaved windows or blocks). The emulator runs in a separate process but on the same 2 cores "
          "(a real Tello encodes on its own hardware), so host figures include its load "
          f"(emulator encode-to-last-datagram median {_f(_g(dflt, 'emulator_encode_to_last_datagram.median_ms'))} ms).", ""]

    L += ["## End to end (bench/e2e.py)", "",
          f"`run_fly` on the emulator's 30 fps 960x720 stream, full pipeline, aircraft airborne, operator + a real "
          f"hand in view; {e2e.get('pairs')} rounds of {e2e.get('window_s')} s windows rotating three conditions: "
          f"the deployed configuration (GIL switch interval {_f(_g(dflt, 'gil_switch_interval_s'), 3)} s, MediaPipe's full hand "
          f"landmark model, RC sender: {e2e.get('rc_sender') or 'thread'}), a short switch interval ({_f(_g(short, 'gil_switch_interval_s'), 3)} s), and the lite hand model "
          "(`perception.hand_model_complexity = 0`, default interval). "
          "Definitions (igate/runlog/schema.py): camera-to-command = t_setpoint − t_rx (last datagram of the frame); "
          "frame age = t_consume − t_rx; transmit wait = t_sent − t_setpoint; RC jitter = |t_send_i − (t_0 + i·100 ms)|.", "",
          "| figure | ours, deployed | ours, short GIL | ours, lite hand model | paper (i7-9750H) | target "
          "| deployed / short / lite |",
          "|---|---|---|---|---|---|---|"]

    def row(label: str, path: str, paper: str, lim: float | None, *, le: bool = True) -> None:
        a, s_, l_ = _g(dflt, path), _g(short, path), _g(lite, path)
        tgt = "–" if lim is None else (f"≤ {lim:g}" if le else f"≥ {lim:g}")
        met = "–" if lim is None else f"{_met(a, lim, le=le)} / {_met(s_, lim, le=le)} / {_met(l_, lim, le=le)}"
        L.append(f"| {label} | {_f(a)} | {_f(s_)} | {_f(l_)} | {paper} | {tgt} | {met} |")

    row("camera-to-command median, ms", "camera_to_command.median_ms", "18.6", 15)
    row("camera-to-command p95, ms", "camera_to_command.p95_ms", "55.2", 40)
    row("camera-to-command p99, ms", "camera_to_command.p99_ms", "–", None)
    row("  … on hand frames, median ms", "camera_to_command_by_stage.hands.median_ms", "–", None)
    row("  … on face frames, median ms", "camera_to_command_by_stage.faces.median_ms", "–", None)
    row("  … on frames with neither, median ms", "camera_to_command_by_stage.none.median_ms", "–", None)
    row("hand landmarks stage median, ms", "stages.hands.median_ms", "24.4–26.7", None)
    row("sustained (consumed) fps", "consumed_fps", "22.3", 29.0, le=False)
    row("emulator sent fps", "emulator_sent_fps", "–", None)
    row("dropped frames (buffer overwrites)", "dropped_frames", "–", None)
    row("backlog: frame-age slope, ms/s", "backlog_slope_ms_per_s", "–", 0.5)
    row("frame age median, ms", "frame_age.median_ms", "4.0", 5)
    row("frame age p95, ms", "frame_age.p95_ms", "30.5", None)
    row("frame age p99, ms", "frame_age.p99_ms", "–", None)
    row("transmit wait median, ms", "transmit_wait.median_ms", "–", None)
    row("transmit wait p95, ms", "transmit_wait.p95_ms", "–", None)
    row("transmit wait p99, ms", "transmit_wait.p99_ms", "–", None)
    row("RC jitter median, ms", "rc_jitter.median_ms", "–", None)
    row("RC jitter p95, ms", "rc_jitter.p95_ms", "–", None)
    row("RC jitter p99, ms", "rc_jitter.p99_ms", "–", 5)
    row("RC |interval − 100 ms| p99, ms", "rc_interval_abs_error.p99_ms", "–", None)
    row("largest gap between decisions, ms", "decision_gap.max_ms", "–", 100)
    row("gate updates per s", "gate_updates_per_s", "–", None)
    L += ["", f"Modes in the windows: deployed {dflt.get('modes')}, short {short.get('modes')}, lite {lite.get('modes')}. "
          f"Run directory: `{e2e.get('run_dir')}` (temporary).", ""]

    L += ["## Per stage, conditioned on execution", "",
          "Isolated: bench/stages.py on one frame sequence of the e2e scene (real x264 → datagrams → reassembly → PyAV). "
          "In pipeline: the e2e run's frames table (default-GIL windows), only rows where the stage ran.", "",
          "| stage | isolated median ms | isolated p95 ms | in pipeline median ms | paper (i7-9750H) | target |",
          "|---|---|---|---|---|---|"]

    def srow(label: str, key: str, pipe: str | None, paper: str, target: str = "–") -> None:
        L.append(f"| {label} | {_f(_g(st, key + '.median_ms'), 2)} | {_f(_g(st, key + '.p95_ms'), 2)} | "
                 f"{_f(_g(dflt, 'stages.' + pipe + '.median_ms'), 2) if pipe else '–'} | {paper} | {target} |")

    srow("decode (+BGR)", "decode", "decode", "–")
    srow("hand landmarks (MediaPipe Hands)", "hand_landmarks", "hands", "24.4–26.7")
    srow("face detection (MediaPipe)", "face_detection", "faces", "–")
    srow("alignment (dlib 5-point, 150 px chip)", "alignment_dlib", None, "–")
    srow("embedding, dlib, in the worker process (per face)", "embedding_dlib_worker", "embedding_job",
         "–", f"≤ 110 (isolated: {_met(_g(st, 'embedding_dlib_worker.median_ms'), 110)}; in pipeline: "
         f"{_met(_g(dflt, 'stages.embedding_job.median_ms'), 110)})")
    srow("embedding, MobileFaceNet-architecture ONNX, 1 thread", "embedding_onnx_mobilefacenet_1thread", None, "9.0–13.0")
    srow("embedding, same, 2 threads", "embedding_onnx_mobilefacenet_2threads", None, "9.0–13.0")
    srow("alignment for ONNX (112 px similarity)", "alignment_arcface", None, "–")
    srow("rule", "rule", "rule", "0.07")
    srow("SVM (features + numpy RBF-SVM)", "svm", None, "0.84", f"≤ 0.1 ({_met(_g(st, 'svm.median_ms'), 0.1)})")
    L += ["", f"SVM: {b.get('stages', {}) and b['stages'].get('svm_support_vectors')} support vectors (notbowen, 42-D). "
          f"ONNX network: {_f(_g(b.get('stages'), 'onnx_params'))} parameters, random weights (timing only).", ""]

    L += ["## Side by side (same run)", "",
          "| comparison | ours | peer | ours / peer | definition |", "|---|---|---|---|---|"]
    lo, lt = _g(sl, "ours.latency") or {}, _g(sl, "djitellopy_BackgroundFrameRead.latency") or {}
    if lo.get("n") and lt.get("n"):
        L.append(f"| stream latency median, ms (vs djitellopy BackgroundFrameRead) | {_f(lo.get('median_ms'))} | "
                 f"{_f(lt.get('median_ms'))} | {_f(lo['median_ms'] / lt['median_ms'], 2)} | emulator encode start → frame "
                 "handed to the consumer, in-image counter, same fanned-out stream |")
        L.append(f"| stream latency p95, ms | {_f(lo.get('p95_ms'))} | {_f(lt.get('p95_ms'))} | "
                 f"{_f(lo['p95_ms'] / lt['p95_ms'], 2)} | targets: median ≤ 10 ms, ≤ ¼ and p95 ≤ 1/10 of djitellopy: "
                 f"{_g(sl, 'targets')} |")
    for key, label in (("notbowen", "notbowen 42-D, 129 SVs"), ("probe_63d_2800", "63-D, 2800 SVs (worst case)")):
        r = svm.get(key) or {}
        if r:
            o, t = _g(r, "numpy_predict_one.median_ms"), _g(r, "sklearn_predict.median_ms")
            L.append(f"| SVM one-sample predict median, ms ({label}) | {_f(o, 4)} | {_f(t, 4)} (scikit-learn) | "
                     f"{_f(o / t if o and t else None, 3)} | numpy predictor vs `SVC.predict(x[None])`, identical labels |")
    if peer:
        L.append(f"| host cost per frame mean, ms (vs kinivi/Kazuhito00 pipeline) | {_f(_g(peer, 'ours.mean_ms'))} | "
                 f"{_f(_g(peer, 'peer.mean_ms'))} | {_f(peer.get('ratio_mean_ours_over_peer'), 2)} | same "
                 f"{peer.get('frames')} decoded frames; peer: Hands every frame + keypoint norm + MLP(20,10); "
                 "ours: Hands every 2nd + rule, faces every 4th + alignment (embedding in its own process) |")
        L.append(f"| host cost per frame median, ms | {_f(_g(peer, 'ours.cost_per_frame.median_ms'))} | "
                 f"{_f(_g(peer, 'peer.cost_per_frame.median_ms'))} | {_f(peer.get('ratio_median_ours_over_peer'), 2)} | |")
        L.append(f"| classifier one-sample median, ms | {_f(_g(peer, 'classifier_one_sample.igate_numpy_svm_predict_one.median_ms'), 4)} (SVM) | "
                 f"{_f(_g(peer, 'classifier_one_sample.sklearn_mlp_predict_proba.median_ms'), 4)} (MLP) | "
                 f"{_f(_g(peer, 'classifier_one_sample.ratio_median_svm_over_mlp'), 3)} | same notbowen rows |")
    L += ["", f"Our frame age at hand-out in the stream-latency run: {_g(sl, 'ours.frame_age_at_handout')}; "
          f"our decode there: {_g(sl, 'ours.decode')}.", ""]

    # Stream latency under load: the same pair of clients while this process's main
    # thread works (idle; MediaPipe Hands back to back; pure Python holding the GIL).
    loads = [("idle main thread", sl), ("main thread runs MediaPipe Hands", b.get("stream_latency_hands") or {}),
             ("main thread runs pure Python", b.get("stream_latency_python") or {})]
    if any(_g(r, "ours.latency.n") for _, r in loads[1:]):
        L += ["### Stream latency by main-thread load (bench/stream_latency.py --load)", "",
              "Both clients in one process, same fanned-out stream; steady = from 2 s after djitellopy's reader "
              "opened; session = every frame from streamon (djitellopy's av.open probe backlog included). "
              "Targets: ours median ≤ 10 ms, ≤ ¼ of djitellopy's median, p95 ≤ 1/10 of djitellopy's p95.", "",
              "| load | window | ours median / p95 ms | djitellopy median / p95 ms | median ratio | p95 ratio | targets met |",
              "|---|---|---|---|---|---|---|"]
        for label, r in loads:
            for win, key, tkey in (("steady", "latency", "targets"), ("session", "latency_session", "targets_session")):
                o = _g(r, f"ours.{key}") or {}
                t = _g(r, f"djitellopy_BackgroundFrameRead.{key}") or {}
                if not (o.get("n") and t.get("n")):
                    continue
                tg = _g(r, tkey) or {}
                met = ", ".join(f"{k.replace('ours_', '')}: {'yes' if v else '**no**'}" for k, v in tg.items())
                L.append(f"| {label} | {win} | {_f(o['median_ms'])} / {_f(o['p95_ms'])} | {_f(t['median_ms'])} / "
                         f"{_f(t['p95_ms'])} | {_f(o['median_ms'] / t['median_ms'], 2)} | "
                         f"{_f(o['p95_ms'] / t['p95_ms'], 3)} | {met} |")
        L.append("")

    sc = _g(b.get("scaling"), "faces") or []
    if sc:
        L += ["## Scaling with faces in view (bench/scaling.py)", "",
              "One session on the ground (the layout must stay in view), scene switched to 0 faces (baseline: "
              "no embedding job), then 1, 2, 4, 8 faces. "
              "Cost per frame = decode + hands + faces + classifier as logged (stages that did not run cost 0). "
              "Gate updates = frames on which a fresh similarity was applied, per second. Periods missed = RC sends "
              "whose setpoint was computed more than one 100 ms period earlier. On time = ≤ 1 % of periods missed "
              "and p99 |RC interval − 100 ms| ≤ 10 ms; the largest gap between decisions is shown beside it "
              "(compare with the 0-face baseline: what the host alone does to it).", "",
              "| faces | detected | cost/frame mean ms | face detection median ms | c2c median ms | fps | "
              "embed job median ms | gate updates/s | max decision gap ms | RC periods missed | "
              "RC p99 jitter ms | RC p99 |interval − 100| ms | on time | fresh scores/s per face (min) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in sc:
            per = r.get("rc_periods") or {}
            L.append(f"| {r['faces_in_view']} | {_f(r['faces_detected_median'], 0)} | {_f(_g(r, 'cost_per_frame.mean_ms'))} | "
                     f"{_f(_g(r, 'faces_stage.median_ms'))} | {_f(_g(r, 'camera_to_command.median_ms'))} | "
                     f"{_f(r['consumed_fps'])} | {_f(_g(r, 'embedding_job.median_ms'))} | {_f(r['gate_updates_per_s'])} | "
                     f"{_f(_g(r, 'decision_gap.max_ms'))} | {per.get('missed', '–')} / {per.get('sends', '–')} | "
                     f"{_f(_g(r, 'rc_jitter.p99_ms'))} | {_f(_g(r, 'rc_interval_abs_error.p99_ms'))} | "
                     f"{_f(r['loop_on_time'])} | {_f(_g(r, 'fresh_scores.min_per_s'), 2)} |")
        emb = _g(b.get("scaling"), "embedder") or {}
        L += ["", f"Embedder: {emb.get('name', '–')} ({emb.get('implementation', '–')}). Embedding policy under test: "
              "with dlib's onnx backend up to the 8 largest fresh faces per job in one onnxruntime call (1 thread), "
              "with dlib-bin 2; one job in flight, a depth-1 pending slot (latest wins), so the loop never waits "
              "for a job; whether the loop stayed on time and every face was re-scored often enough are measured, "
              "not assumed (on a machine loaded by other work, the nice +5 embedder process starves first).", ""]
    em = _g(b.get("embedder"), "per_face") or {}
    if em:
        e = b["embedder"]
        L += ["## dlib's descriptor: dlib-bin against its onnxruntime rebuild (bench/embedder.py)", "",
              f"Interleaved in one process, {e['rounds']} rounds on {e['chips']} real chips; load average "
              f"{_f(e['loadavg_before'][0], 2)} before, {_f(e['loadavg_after'][0], 2)} after.", "",
              "| implementation | per face median ms | p95 ms | paired ratio to dlib-bin |", "|---|---|---|---|"]
        for k, v in em.items():
            L.append(f"| {k} | {_f(v.get('median_ms'))} | {_f(v.get('p95_ms'))} | "
                     f"{_f(e['median_paired_ratio_to_dlib_bin'].get(k), 3) if k != 'dlib_bin' else '1'} |")
        bj = e.get("batch_job") or {}
        L += ["", "onnx job (one call on a batch): " + ", ".join(f"{k} {_f(v.get('median_ms'))} ms" for k, v in bj.items()),
              f"Equivalence on these chips: min cosine {e['equivalence']['min_cosine_onnx_vs_dlib']:.8f}, "
              f"max |diff| {e['equivalence']['max_abs_diff']:.2e}.", ""]
    pol = _g(b.get("embedder_policy"), "policy_8_faces") or {}
    if pol:
        L += ["Embedding policy with 8 fresh faces offered at 7.5 Hz (bench/embedder.py --policy-only; the worker "
              "as configured, backends alternating per window): fresh scores per second per face (min over faces), "
              "per window: " + "; ".join(f"{k} " + ", ".join(_f(w['min_per_s'], 2) for w in v['windows'])
                                         for k, v in pol.items()), ""]
    L += _hands_section(b.get("binding") or {}, b.get("e2e_hands") or {})
    return "\n".join(L) + "\n"
