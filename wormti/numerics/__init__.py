"""Cases -> arrays: the grid, the static initial state, the batch, the reduction of outputs. NumPy only."""
