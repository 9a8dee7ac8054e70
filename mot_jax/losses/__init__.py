"""Losses with their own learnable parameters (the BEV extension's eq. 7-11: :mod:`.bev`)."""
