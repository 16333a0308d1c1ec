"""The README's Python example runs as printed (the README is the contract with users)."""
import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / 'README.md'


def test_readme_api_example_runs():
    text = README.read_text()
    blocks = re.findall(r'```python\n(.*?)```', text, flags=re.S)
    assert blocks, 'README has no python example'
    ns: dict = {}
    exec(compile(blocks[0], 'README.md', 'exec'), ns)
    res = ns['res']
    assert res.converged and res.lower <= res.value <= res.upper
    np.testing.assert_allclose(res.learner_marginals.sum(1), 1.0)
    assert ns['fitted'].converged


def test_readme_quick_start_names_the_scripts_ci_runs():
    text = README.read_text()
    assert 'bash run.sh' in text and 'bash test.sh' in text
    ci = (README.parent / '.ci' / 'run').read_text()
    assert 'bash test.sh' in ci
