"""Tracking: fixed-capacity state, host association, lifecycle and the frame loop."""
