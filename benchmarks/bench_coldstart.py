"""Cold-start cost of the compiled kernels: prints figures, asserts nothing.

    python benchmarks/bench_coldstart.py

Runs fresh Python processes that import the core and solve one camera game twice, and prints
the import time, the first solve (which loads or compiles the numba kernels) and the second:

* ``cached``: numba's cache as it is (compiled code next to kernels.py after the first run);
* ``cold``: an empty cache directory (NUMBA_CACHE_DIR, in-tree cache not used), so every kernel
  compiles, as on the first run after an install or an upgrade of numba;
* ``numpy``: the reference kernels (no numba code runs), for comparison.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from aioc_ros.core import solve_game
from aioc_ros.tasks import camera
from aioc_ros.tasks.camera.sequences import CameraSequence
t1 = time.perf_counter()
kernels = sys.argv[1]
rng = np.random.default_rng(0)
game = rng.integers(0, 2, (376, 14)).astype(float)
seq = CameraSequence(game, np.zeros(376), 60.0, 'cold')
d = camera.demonstration_from_sequence(seq, with_start=True)
w = rng.normal(size=d.features.n_features)
t2 = time.perf_counter()
solve_game(d.demonstrator, d.learner, d.loss, d.features, w, kernels=kernels)
t3 = time.perf_counter()
solve_game(d.demonstrator, d.learner, d.loss, d.features, w, kernels=kernels)
t4 = time.perf_counter()
print(json.dumps(dict(import_s=t1 - t0, first_s=t3 - t2, second_s=t4 - t3)))
'''


def run(kernels: str, env_extra: dict) -> dict:
    env = dict(os.environ, **env_extra)
    out = subprocess.run([sys.executable, '-c', CHILD, kernels], capture_output=True, text=True,
                         env=env, cwd=ROOT, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    print('| case | import s | first solve s | second solve s |')
    print('|---|---|---|---|')
    run('numba', {})                       # make sure the in-tree cache exists
    with tempfile.TemporaryDirectory() as tmp:
        cases = [('cached', 'numba', {}),
                 ('cold (empty cache)', 'numba', {'NUMBA_CACHE_DIR': tmp,
                                                  'NUMBA_CACHE_LOCATOR_CLASSES':
                                                      'UserProvidedCacheLocator'}),
                 ('numpy reference', 'numpy', {})]
        for name, kernels, env in cases:
            r = run(kernels, env)
            print(f"| {name} | {r['import_s']:.2f} | {r['first_s']:.2f} | {r['second_s']:.3f} |",
                  flush=True)


if __name__ == '__main__':
    main()
