"""classifier: the paper's 1D-CNN trained on gearte datasets (PyTorch). Never imports FMU code."""
