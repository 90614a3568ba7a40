"""The camera pose network (after DISN): model, dataset, training loop, ONNX export, CLI."""
