"""Readers and writers of input and interchange formats, one module per format."""
