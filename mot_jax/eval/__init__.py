"""Evaluation: MOTChallenge 2D box metrics (``metrics``, following TrackEval) and next-frame
prediction metrics of motion models (``prediction``)."""
