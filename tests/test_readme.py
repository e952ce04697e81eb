"""The README's example runs as written."""

import re
import runpy
from pathlib import Path


def test_readme_example_runs(tmp_path, capsys):
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    assert blocks, "the README has a python example"
    script = tmp_path / "example.py"
    script.write_text(blocks[0])
    runpy.run_path(str(script), run_name="__main__")
    out = capsys.readouterr().out.split("\n")
    assert out[0] == "(1, 1)"
    assert float(out[1]) < 1e-12
