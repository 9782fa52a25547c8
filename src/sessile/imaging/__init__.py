"""Synthetic microscopy and the segmentation round trip.

:mod:`.render` turns a colony into a phase-contrast or fluorescence micrograph with its
ground-truth label mask; :mod:`.segment` segments a micrograph into label masks (a classical
scikit-image pipeline, or Omnipose/Cellpose when the ``segment`` extra is installed);
:mod:`.roundtrip` matches recovered cells to the truth and scores what segmentation does to
detection, geometry, the contact network and the microdomains.
"""
