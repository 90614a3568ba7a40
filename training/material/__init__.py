"""Material prediction network (paper section 4.2): model, data, losses, training loop, ONNX export."""
