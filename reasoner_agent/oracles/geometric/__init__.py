"""Oracles that need no weights: ``geometric`` reasons from the RGB-D pixels
(segmentation, shape, wording); ``annotation`` answers from the simulated
scene's ground truth. Both spread their picks along a grasp part the way an
LMM does (``along_part``)."""
