"""Siamese appearance (paper Sec. III-B..D): crops, embedding, eq. 4 cost and eq. 6 update."""
