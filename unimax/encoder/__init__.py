"""Stage 1: a classification-based encoder whose class means are uniformly spread cluster centers.

Later stages need only :func:`unimax.encoder.artifact.load_encoder_artifact` (centers, clip names, dataset hash
and an encoder for windows of per-frame features).
"""
