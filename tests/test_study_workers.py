"""The study's local worker processes compile kernels whatever the parent's main module imported."""
from __future__ import annotations

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent('''
    import traceback
    from sessile.cli import main  # as the `sessile` console script does: re-imported by each spawned worker

    def job():
        try:
            import numba

            @numba.njit(cache=False)  # a compilation after the worker's threads launched
            def add_one(x):
                return x + 1

            return "ok %d %d" % (add_one(1), numba.get_num_threads())
        except Exception:
            return traceback.format_exc()

    if __name__ == "__main__":
        from sessile.study.executor import local_executor
        with local_executor(1) as pool:
            print(pool.submit(job).result())
''')


def test_a_worker_spawned_from_the_console_script_compiles_with_one_thread(tmp_path):
    # before the fix: "Cannot set NUMBA_NUM_THREADS to a different value once the threads have
    # been launched", so `sessile study --quick` failed every task on a fresh install (cold cache)
    script = tmp_path / "console_like.py"
    script.write_text(SCRIPT)
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok 2 1", res.stdout + res.stderr
