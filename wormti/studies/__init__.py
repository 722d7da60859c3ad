"""Many runs: sweep files, planning into batches, shards, local and Dask runners, the benchmark."""
