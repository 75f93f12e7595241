"""What the training's determinism claim promises: the same seed and config on the same machine
and build give the same bits. (On another CPU or build the floating-point reductions of torch and
BLAS may differ, so the weights differ while the trained rider's survival is the same; nothing here
compares a retrain with the shipped rider's weights.)"""

from __future__ import annotations

import numpy as np
import pytest

from riders.rl.config import load_config
from tests.helpers import PPO_YAML, ROOT, TINY_DETERMINISM


@pytest.mark.rl
def test_same_seed_same_machine_gives_the_same_bits(tmp_path):
    from riders.rl.training import train

    def run(name, overrides):
        config = load_config(PPO_YAML, "bikegym/Treadmill-v0", overrides)
        out = train(config, tmp_path / name, progress=False)
        with np.load(out / "rider.npz", allow_pickle=False) as f:
            return {k: f[k] for k in f.files if k != "meta"}

    a, b = run("a", TINY_DETERMINISM), run("b", TINY_DETERMINISM)
    assert a.keys() == b.keys() and "w0" in a
    for key in a:
        assert np.array_equal(a[key], b[key]), key  # bit for bit, not merely close
    c = run("c", [*TINY_DETERMINISM, "seed=1"])
    assert not np.array_equal(a["w0"], c["w0"])  # ... and the seed matters


@pytest.mark.parametrize("missing", ["torch", "stable_baselines3"])
def test_training_without_the_rl_extra_is_one_line_and_exit_2(tmp_path, missing):
    """A core-only install: ``train/ppo.py`` says to install ``.[rl]`` instead of a traceback."""
    import subprocess
    import sys

    code = (
        # a finder that refuses NAME: `import NAME` fails as if it were not installed (a None in
        # sys.modules would also fail, but trips SciPy's array-API probe of sys.modules['torch'])
        "import sys, importlib.abc\n"
        "class Absent(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        f"        if name.split('.')[0] == {missing!r}:\n"
        "            raise ModuleNotFoundError(f'No module named {name!r}', name=name)\n"
        "sys.meta_path.insert(0, Absent())\n"
        "from riders.cli.train_ppo import main\n"
        f"sys.exit(main(['--out', {str(tmp_path / 'run')!r}]))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "[rl]" in lines[0] and missing in lines[0], proc.stderr
    assert not (tmp_path / "run").exists()
