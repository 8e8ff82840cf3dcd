"""The evaluation against motion capture: the ground truth on the plane, clock sync, the
trial's reference, other sources as estimates (wheel odometry, ``--estimate``, the OpenCV
baseline), percent errors and the standard metrics.
"""
