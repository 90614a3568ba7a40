"""Training code for the three networks; needs the ``train`` extra (torch, onnx)."""
