"""Running the network: torch and ONNX Runtime runners, the log pipeline of `infer`."""
