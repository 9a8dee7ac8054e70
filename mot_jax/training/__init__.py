"""Training loops, checkpointing and metric logging."""
