"""The `wormti` command line: a thin click skin over the library (installed as `wormti_cli`)."""
