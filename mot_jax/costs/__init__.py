"""Cost terms of the association, one registered part each (:mod:`mot_jax.registry`).

A stage's ``cost`` is a weighted sum of these and its ``gates`` name those whose thresholds
must admit a pair (:mod:`mot_jax.tracking.stages`). 2D: ``iou`` (eq. 5's IoU distance),
``mahalanobis`` (Deep SORT's gating distance), ``siamese`` (eq. 4's appearance cost) and
``mobilenet`` (cosine distance of MobileNetV2 features), and OC-SORT's observation-centric
``iou_last`` (the IoU distance of a track's last observed box, its recovery stage OCR) and
``ocm`` (its velocity-direction consistency), Hybrid-SORT's ``hmiou`` (height-modulated IoU
distance) and BoostTrack's ``shape`` (width / height similarity, added to an IoU cost). 3D:
``iou3d``, ``bev_iou``, ``giou3d``.
"""
