"""igate.identity -- the identity gate (paper Sec. III-C, V-C).

Modules (import what you need; nothing heavy is imported here):
  embedder      Embedder interface, EmbedderSpec (picklable recipe), typed errors
  align         dlib 5-point chip on a MediaPipe box, ArcFace similarity alignment, padded crop
  dlib_embedder default backend (dlib ResNet v1, 128-D, unit-normalised)
  onnx_embedder user-supplied ArcFace ONNX model (112x112, (x-127.5)/127.5)
  worker        EmbedderWorker: the embedder in a spawned process, latest-wins, non-blocking
  gate          SchmittGate: Eq. 2 + freshness (Delta_max) + absence close; GateState records
  enrol         enrol() -> Template (memory only: refuses pickling/copy, prints no components)
  live          IdentityStep: worker + template + gate, one step per frame/tick (+ RecordedIdentityStep)

Offline evaluation (evaluate, calibrate, sweep, ...) lives in igate.analysis.faces.
"""
