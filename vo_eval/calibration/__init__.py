"""Noise calibration from a stationary capture (Section III-B, Fig. 2 of the paper).

With the camera at rest every change of a feature's 3-D location is sensor noise. The
pieces, in the order a capture flows through them:

1. Stationarity (:class:`StationarySegmenter`): ground-truth poses (averaged over a
   short window so mocap noise does not read as motion) or, without ground truth, the
   mean grey-level change of a blurred thumbnail, each against the first frame of the
   current window. A change beyond the threshold starts a new window.
2. Tracking (:class:`FeatureTracker`): features of each frame, in the camera optical
   frame, matched to the running mean location of the tracks by mutual nearest
   neighbour within a gate scaled by the predicted bound (E2/E5/E6).
3. Per-feature statistics (:func:`track_statistics`): maximum deviation from the mean in
   x, y, z (the paper's Fig. 2 quantity), the standard deviation, and the pixel
   localisation error inverted from E5/E6.
4. Raw depth per pixel on a grid (:func:`pixel_depth_statistics`): how many distinct
   raw values a pixel takes (the paper saw up to four), the spacing of consecutive
   values (the quantisation step ``Qz`` of E1), the range.
5. Fits (:func:`summarise`): ``dz = c z²`` by a robust least-squares fit of the
   per-feature maximum depth deviation, with a seeded bootstrap uncertainty; the
   coverage bound (the smallest c that holds the chosen fraction of features); E1's
   coefficient from the raw steps; ``du = dv``; a calibrated :class:`SensorConfig`.

Only the time-varying part of E5/E6 is observable at rest: the calibration errors
``d_fx``, ``d_u0`` (and ``d_fy``, ``d_v0``) are constant offsets that never move a
feature away from its own mean, so they are carried over from the configured model.

Modules, in that order: :mod:`~vo_eval.calibration.options` (the thresholds),
:mod:`~vo_eval.calibration.stationarity`, :mod:`~vo_eval.calibration.tracking` (tracks
and their statistics), :mod:`~vo_eval.calibration.raw_depth`,
:mod:`~vo_eval.calibration.fits` (estimates with bootstrap spreads) and
:mod:`~vo_eval.calibration.summary` (the calibrated model). What the command reads and
writes is :mod:`vo_eval.app.calibrate`.
"""
