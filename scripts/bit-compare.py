"""Whether two source trees' engines give bit-for-bit the same outputs: the engine tests' batches and the default case.

    python scripts/bit-compare.py BASE_TREE NEW_TREE

Each tree runs in its own process (its packages first on the path, its own empty kernel cache) on the batches of
`tests/engine_cases.py` (the cross-check's one-instance-per-feature batch under both friction laws, the
mixed-node-count batches under both) and the default case shortened to 10 s, and saves every output array; the
arrays are then compared with `numpy.array_equal` (NaN equal to NaN). Prints the count and the names that differ.
"""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parent.parent / "tests"
RUN = """
import dataclasses, sys
import numpy as np
sys.path.insert(0, sys.argv[2])
from engine_cases import LAWS, batch_for, mixed_batches
from wormti.model.casefile import load_case
from wormti.numerics.batch import build_batch
from wormti.simulate import run_raw, run_raw_many
out = {}
def put(tag, raw):
    for f in dataclasses.fields(raw):
        v = getattr(raw, f.name)
        if isinstance(v, np.ndarray):
            out[f"{tag}/{f.name}"] = v
for law in LAWS:
    put(f"crosscheck_{law}", run_raw(batch_for(law)[0]))
    for i, r in enumerate(run_raw_many(mixed_batches(law))):
        put(f"mixed_{law}_{i}", r)
put("default", run_raw(build_batch([load_case(None, ["numerics.duration_s=10"])[0]])))
np.savez(sys.argv[1], **out)
"""


def outputs(tree: str, folder: Path) -> dict:
    """Every output array of `tree`'s engine on the batches above (run in `folder`, with its own kernel cache)."""
    folder.mkdir()
    env = {**os.environ, "PYTHONPATH": str(Path(tree).resolve()), "WORMTI_CACHE_DIR": str(folder / "cache")}
    subprocess.run([sys.executable, "-c", RUN, str(folder / "out.npz"), str(TESTS)], check=True, env=env)
    return dict(np.load(folder / "out.npz"))


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        a, b = (outputs(tree, Path(tmp) / f"tree{i}") for i, tree in enumerate(sys.argv[1:3]))
    names = sorted(set(a) | set(b))
    differ = [k for k in names if k not in a or k not in b or a[k].shape != b[k].shape
              or not np.array_equal(a[k], b[k], equal_nan=True)]
    print(f"{len(names)} arrays compared; {len(differ)} differ{': ' if differ else ''}{', '.join(differ)}")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
