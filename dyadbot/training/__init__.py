"""Training side of the generator (PyTorch): VQ-VAEs, face regressor, shared loop, export.

Only this package imports torch, and only in the modules that need it: `config`, `parts`,
`rotation6d` (numpy half) and `manifest` are torch-free, so the onnxruntime runtime can read
a model directory with them. See docs/training.md.
"""
