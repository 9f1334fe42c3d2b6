"""Twins of real rigs: the bench's measurement chain fitted to recordings (``bench calibrate``).

``conditions`` (what a fit is given, checked; light enough for the API), ``calibrate`` (the fit,
which runs the engine), ``results``, ``compare`` (recording against twin) and ``manifest``
(recordings of one rig from files).
"""
