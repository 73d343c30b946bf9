"""Running the network: torch and ONNX Runtime runners, inference on logs, the speed bench."""
