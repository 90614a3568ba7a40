"""The transfer pipeline's stages: photo, pose, projection, translation, prediction, assignment.

The CLI (``tmt transfer``) and the Celery worker call the same ``services.pipeline`` code.
Inference uses onnxruntime only; nothing here imports torch.
"""
