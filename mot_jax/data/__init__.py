"""Readers and writers for MOTChallenge, KITTI tracking and the synthetic scenes."""
