"""Motion models: swappable parts of the tracker (Kalman, LSTM 2D, LSTM BEV)."""
