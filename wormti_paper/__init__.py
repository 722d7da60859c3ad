"""The paper's reproduction, on top of wormti: its studies (TOML, package data), claims and report.

Wang, Ni, Wang, "A new drilling method - earthworm-like vibration drilling", PLoS ONE 13(4): e0194582 (2018).
`wormti reproduce` runs it. Nothing in `wormti` imports this package.
"""
