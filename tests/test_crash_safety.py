"""SIGKILL a trajectory writer at random moments; every finished frame must stay readable.

A child process appends frames (and, in alternate trials, first resumes the file the previous
killed child left, which rewrites it) and reports each frame index once ``append_frame``
has returned. The parent kills it after a random delay and checks that the file opens, holds
at least every reported frame, and that every frame it holds is exactly the one written.
"""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sessile.io.trajectory import Trajectory

from io_helpers import assert_colony_equal, synthetic_colony

TESTS_DIR = Path(__file__).parent

CHILD = r"""
import sys
sys.path.insert(0, sys.argv[3])
import numpy as np
from io_helpers import synthetic_colony
from sessile.io.trajectory import TrajectoryWriter

def frame_size(k):  # keep equal to frame_size() below
    return 200 + (k * 7919) % 6000

path, resume = sys.argv[1], sys.argv[2] == "1"
w = TrajectoryWriter(path, config_json='{"trial": 1}', dim=2, resume=resume)
print("ready", w.last_frame, flush=True)
k = w.last_frame + 1
while True:
    col = synthetic_colony(frame_size(k), seed=k, t=0.5 * k, step=k)
    w.add_lineage(col.id, col.parent, col.birth_time)
    w.append_frame(col, extra={"force": np.full((col.n, 2), float(k))}, state={"k": k})
    print(k, flush=True)
    k += 1
"""


def frame_size(k: int) -> int:
    return 200 + (k * 7919) % 6000


def _expected(k):
    return synthetic_colony(frame_size(k), seed=k, t=0.5 * k, step=k)


def _check_file(path: Path, reported: int) -> int:
    """Every frame in the file equals the one written; at least `reported` + 1 frames."""
    with Trajectory(path) as traj:
        n = len(traj)
        assert n >= reported + 1, f"file has {n} frames, child had finished frame {reported}"
        for k in range(n):
            assert_colony_equal(traj.frame(k), _expected(k))
            assert traj.state(k) == {"k": k}
            assert np.all(traj.extra(k, "force") == k)
        lineage = traj.lineage()
        assert len(lineage) == sum(frame_size(k) for k in range(n))
    return n


def test_sigkill_at_random_moments_leaves_finished_frames_readable(tmp_path):
    rng = random.Random(20240607)
    path = tmp_path / "killed.h5"
    # up to 12 trials in 15 s, but never fewer than 6 with 2 resumes (a loaded machine once
    # managed only 6 trials with 1 resume in 15 s); 180 s is only a guard against a hang
    deadline = time.monotonic() + 15.0
    guard = time.monotonic() + 180.0
    trials = frames_seen = resumed_trials = 0
    while trials < 12 and (time.monotonic() < deadline or trials < 6 or resumed_trials < 2) \
            and time.monotonic() < guard:
        resume = path.exists() and trials % 2 == 1
        child = subprocess.Popen([sys.executable, "-c", CHILD, str(path), "1" if resume else "0", str(TESTS_DIR)],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        first = child.stdout.readline().split()
        if not first or first[0] != "ready":
            child.kill()
            pytest.fail(f"child failed to start: {first} {child.stderr.read()}")
        # Kill at a random moment; sometimes immediately (during the resume copy / first frame).
        time.sleep(rng.choice([0.0, rng.uniform(0.0, 0.01), rng.uniform(0.0, 0.4)]))
        os.kill(child.pid, signal.SIGKILL)
        out, err = child.communicate()
        assert child.returncode == -signal.SIGKILL, err
        lines = [ln for ln in out.split("\n") if ln.strip()]
        reported = int(lines[-1]) if lines else int(first[1])
        if path.exists():
            frames_seen = max(frames_seen, _check_file(path, reported))
        else:
            assert reported == -1, "frames were reported but the file is missing"
        trials += 1
        resumed_trials += resume
    assert trials >= 6 and resumed_trials >= 2 and frames_seen > 0
