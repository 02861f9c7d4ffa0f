"""Perception: from body keypoints to a diver's identity.

A library first: plain functions and scikit-learn-style estimators on numpy
arrays, batch-first — ``(N, 17, 3)`` COCO keypoints → ``(N, 45)`` ADRs →
``(N, 16)`` embeddings → identities. The ``diverid`` command is a thin layer
over it. Nothing here imports :mod:`mission`.
"""
