"""docs/navigation.md's example runs as printed and plans a path the learner can follow."""
import re
from pathlib import Path

import numpy as np

DOC = Path(__file__).resolve().parents[1] / 'docs' / 'navigation.md'


def test_navigation_doc_example_runs():
    import rclpy  # noqa: F401  (ros extra, installed by test.sh: missing, it fails, not skips)
    blocks = re.findall(r'```python\n(.*?)```', DOC.read_text(), flags=re.S)
    assert blocks, 'docs/navigation.md has no python example'
    ns: dict = {}
    exec(compile(blocks[0], str(DOC), 'exec'), ns)
    out, t, path = ns['out'], ns['t'], ns['path']
    assert out.states[0] == t.start and not t.obstacles[out.states].any()
    assert len(path.poses) == out.states.size == ns['task'].horizon
    np.testing.assert_allclose(out.marginals.sum(axis=1), 1.0)
