"""Limits of a sliding string (engineering.md §14): lockup and reach, without and with the tools, and their odds
under friction uncertainty. Beside `studies` and `placement`: built on numerics (statics, load cases, buckling)
and the simulation runner."""
