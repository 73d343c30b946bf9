"""ONNX export with a CPU-friendly graph, and INT8 quantization."""
