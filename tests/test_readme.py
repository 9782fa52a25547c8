"""The README's Python examples name things that exist (a renamed module broke one once)."""
import importlib
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def test_every_import_in_the_readme_examples_resolves():
    lines = [ln.strip() for block in _python_blocks() for ln in block.splitlines()]
    imports = [ln for ln in lines if ln.startswith(("from sessile", "import sessile"))]
    assert imports, "the README has Python examples"
    for line in imports:
        code = line.split("#")[0].strip()
        m = re.fullmatch(r"from (\S+) import (.+)", code)
        if m:
            module = importlib.import_module(m.group(1))
            for name in (n.strip() for n in m.group(2).split(",")):
                assert hasattr(module, name) or importlib.util.find_spec(f"{m.group(1)}.{name}"), (line, name)
        else:
            importlib.import_module(code.split()[1])
