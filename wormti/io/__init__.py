"""Files: results and optimisation records (HDF5), sweep shards, atomic writes and locks."""
