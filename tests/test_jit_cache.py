"""numba's on-disk cache goes stale when an inlined callee in another file changes
(sessile.jit.stamp_caches): checked on a throw-away package in subprocesses, and on
every cached kernel of sessile."""
from __future__ import annotations

import importlib
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numba
import pytest

from sessile import jit, sources

HELPER = "from numba import njit\n\n@njit(inline='always', cache=True)\ndef g():\n    return {value}\n"
KERNEL = "from numba import njit\n\nfrom .helper import g\n\n@njit(cache=True)\ndef f():\n    return g()\n"


def _call(tmp_path: Path, stamped: bool) -> int:
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(tmp_path)!r})
        if {stamped!r}:
            from sessile.jit import stamp_caches
            stamp_caches({str(tmp_path / 'pkg')!r})
        from pkg.kernel import f
        print(f())
    """)
    env = dict(os.environ)
    env.pop("NUMBA_CACHE_DIR", None)  # the cache next to the sources, as for a user
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    return int(out.stdout.split()[-1])


def _package(tmp_path: Path, value: int) -> None:
    pkg = tmp_path / "pkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "helper.py").write_text(HELPER.format(value=value))
    (pkg / "kernel.py").write_text(KERNEL)


@pytest.mark.parametrize("stamped", [False, True])
def test_an_edit_of_an_inlined_callee_recompiles_only_when_stamped(tmp_path, stamped):
    _package(tmp_path, 1)
    assert _call(tmp_path, stamped) == 1  # compiled and cached
    _package(tmp_path, 2)  # kernel.py unchanged, its inlined callee edited
    value = _call(tmp_path, stamped)
    if stamped:
        assert value == 2
    elif value == 2:  # pragma: no cover - depends on the numba release
        pytest.skip("this numba release tracks inlined callees itself")
    else:  # numba alone loads the stale kernel: the bug the stamp fixes
        assert value == 1


def test_a_kernel_compiled_by_a_process_that_predates_an_edit_is_not_loaded_after_it(tmp_path):
    """A process that loaded the old callee, then saw the file edited, then compiled the kernel,
    must not file that kernel (built from the old callee) under the new sources' stamp: a fresh
    process after it compiles the new callee (sessile.sources.process_stamp)."""
    _package(tmp_path, 1)
    assert _call(tmp_path, True) == 1
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(tmp_path)!r})
        from sessile.jit import stamp_caches
        stamp_caches({str(tmp_path / 'pkg')!r})
        import pkg.helper                                   # the old callee is loaded,
        open({str(tmp_path / 'pkg' / 'helper.py')!r}, "w").write({HELPER.format(value=22)!r})  # then edited,
        from pkg.kernel import f                            # then the kernel is compiled
        print(f())
    """)
    env = dict(os.environ)
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.split()[-1]) == 1  # its own modules are the old ones
    assert _call(tmp_path, True) == 22


def _cached_dispatchers(module):
    for name, obj in vars(module).items():
        if isinstance(obj, numba.core.registry.CPUDispatcher) and obj.__module__ == module.__name__:
            impl = getattr(obj._cache, "_impl", None)
            if impl is not None:
                yield name, impl._locator


@pytest.mark.parametrize("name", ["sessile.engine.cpu.kernels", "sessile.engine.cpu.neighbours",
                                  "sessile.engine.cpu.division", "sessile.engine.cpu3d.kernels",
                                  "sessile.engine.cpu3d.neighbours", "sessile.engine.cpu3d.division",
                                  "sessile.analysis.geometry",
                                  "sessile.analysis.measures._pairs", "sessile.analysis.measures.domains",
                                  "sessile.analysis.measures.packing", "sessile.analysis.detection.louvain",
                                  "sessile.analysis.network.contacts"])
def test_every_cached_sessile_kernel_carries_the_package_digest(name):
    module = importlib.import_module(name)
    found = list(_cached_dispatchers(module))
    assert found, f"{name}: no cached kernels found"
    root = str(Path(jit.__file__).resolve().parent)
    for fname, locator in found:
        assert type(locator).__name__.startswith("Stamped"), f"{name}.{fname}: {type(locator).__name__}"
        assert locator.get_source_stamp()[1] == sources.kernel_sources_digest(root)


def test_the_digest_covers_physics_and_kernel_files_only(tmp_path):
    (tmp_path / "physics").mkdir()
    (tmp_path / "physics" / "law.py").write_text("x = 1\n")
    (tmp_path / "kernels.py").write_text("from numba import njit\n")
    (tmp_path / "cli.py").write_text("print('hello')\n")
    before = sources.kernel_sources_digest(str(tmp_path))
    (tmp_path / "cli.py").write_text("print('changed')\n")
    assert sources.kernel_sources_digest(str(tmp_path)) == before
    for path in ("physics/law.py", "kernels.py"):
        (tmp_path / path).write_text((tmp_path / path).read_text() + "# edited\n")
        changed = sources.kernel_sources_digest(str(tmp_path))
        assert changed != before, path
        before = changed


def test_the_cuda_backend_stamps_numba_cudas_own_cache():
    """numba-cuda has its own copy of numba's caching module; the CUDA kernels inline the same
    physics, so the CUDA backend registers the stamped locators there too (checked under
    the simulator, in a subprocess: importing numba.cuda needs no GPU)."""
    code = textwrap.dedent("""
        import sessile.engine.cuda.device
        from numba.cuda.core import caching
        print(caching.CacheImpl._locator_classes[0].__name__)
    """)
    env = {**os.environ, "NUMBA_ENABLE_CUDASIM": "1"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-1].startswith("Stamped")


def test_an_editors_lock_file_does_not_break_the_digest(tmp_path):
    """Emacs keeps ``.#name.py`` as a dangling symlink while a buffer is modified; the digest
    (computed when every kernel is decorated, i.e. at import) must skip it, and directories
    or files that vanish, instead of failing the import."""
    (tmp_path / "physics").mkdir()
    (tmp_path / "physics" / "law.py").write_text("x = 1\n")
    before = sources.kernel_sources_digest(str(tmp_path))
    (tmp_path / "physics" / ".#law.py").symlink_to(tmp_path / "nowhere" / "lock")
    (tmp_path / "physics" / "folder.py").mkdir()
    assert sources.kernel_sources_digest(str(tmp_path)) == before
