"""Deterministic synthetic pedestrian scenes in MOTChallenge (MOT17) layout: the embedded default.

A scene is a ground plane seen by a fixed (or gently panning) camera. Pedestrian-like upright
boxes walk across it, entering and leaving through the left/right image borders, with smooth
piecewise-constant velocities, occasional stops, and paths made to cross so that every sequence
has occlusions and identity-swapping opportunities. A simulated detector turns the ground truth
into noisy detections (misses that grow with occlusion, box jitter, false positives).

Run recipe (about 1-2 s on 2 CPU cores for the default 150 frames at 640x480)::

  python data_prep/make_synthetic.py --out out/synthetic --seed 0

Layout written by :func:`generate_sequence`::

  OUT/<name>/seqinfo.ini     [Sequence] name, imDir=img1, frameRate, seqLength, imWidth, imHeight,
                             imExt=.jpg
  OUT/<name>/img1/000001.jpg rendered frames (JPEG quality ``jpeg_quality``)
  OUT/<name>/gt/gt.txt       frame,id,x,y,w,h,1,1,visibility    (sorted by frame, then id)
  OUT/<name>/det/det.txt     frame,-1,x,y,w,h,score,-1,-1,-1    (sorted by frame, shuffled within)
  OUT/<name>/det/det_gt_ids.txt  per det.txt row, the gt id it was drawn from (-1 = false positive)

Modules, one concern each: :mod:`~mot_jax.synthetic.scene` (trajectories, visibility, the
simulated detector), :mod:`~mot_jax.synthetic.render` (pixels), :mod:`~mot_jax.synthetic.write`
(the sequence folder).

Conventions:

* Frames count from 1; boxes are top-left x, y, width, height in pixels, rounded to 2 decimals
  (the in-memory :class:`SceneData` holds the rounded values, so disk and memory agree exactly).
* Depth: a box whose bottom edge is lower in the image is nearer (ground-plane perspective);
  ties go to the larger id. Nearer boxes occlude farther ones, both in the pixels and in the
  visibility.
* Visibility = area of the box that is inside the image and not covered by any nearer box,
  divided by the full box area. The part outside the image counts as not visible (a box
  half outside the image has visibility <= 0.5). Computed exactly on rectangles.
* gt rows exist for every frame in which the box overlaps the image (truncated boxes keep their
  unclipped coordinates, as in MOT17); detections are clipped to the image.
* Ids are 1..K in order of first appearance.

Randomness comes from ``np.random.default_rng`` streams spawned from one ``SeedSequence(seed)``,
one per consumer (motion, detector, appearance/background), so changing a detector setting does
not change the trajectories, and the same seed always gives byte-identical files.
"""

from mot_jax.synthetic.render import render_frames
from mot_jax.synthetic.scene import (SceneConfig, SceneData, compute_visibility, depth_order,
                                     simulate)
from mot_jax.synthetic.write import (format_det, format_det_ids, format_gt, format_seqinfo,
                                     generate_dataset, generate_sequence)

__all__ = ["SceneConfig", "SceneData", "compute_visibility", "depth_order", "simulate",
           "render_frames", "format_gt", "format_det", "format_det_ids", "format_seqinfo",
           "generate_sequence", "generate_dataset"]
