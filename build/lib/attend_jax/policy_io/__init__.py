"""Exported policies: the numpy + JSON format, ONNX conversion and the one loader of exported policies."""
