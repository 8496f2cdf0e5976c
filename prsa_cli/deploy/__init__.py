"""The path to a robot: a policy as ONNX plus the description of its observation
(:mod:`.onnx_policy`), and the scan → observation → action core that a robot node runs
(:mod:`.runtime`)."""
