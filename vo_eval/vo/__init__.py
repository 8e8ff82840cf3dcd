"""The planar 1-point visual odometry of Fabian & Clayton (2014), E1–E25.

The sensor model, features, matching, kinematics, bounds, weighting and the frame loop;
it never imports the evaluation (:mod:`vo_eval.eval`), so the method cannot look at the
ground truth (``tests/test_layers.py``).
"""
