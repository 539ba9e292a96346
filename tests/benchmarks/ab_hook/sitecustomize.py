"""Side-by-side (A/B) benchmarks of two versions of evofarm in one session.

With this directory on PYTHONPATH and EVOFARM_ROOT naming another checkout (e.g. made with
`git worktree add /tmp/ab_old <commit>`), every Python process that imports evofarm — the
benchmark, and the servers and workers it starts, which inherit the environment — imports
that checkout's code instead of this one's (it remaps the editable install's paths). The
benchmark's own code still comes from the current directory, so one harness measures both:

    PYTHONPATH=tests/benchmarks/ab_hook EVOFARM_ROOT=/tmp/ab_old \\
        .venv/bin/python -m tests.benchmarks.bench_farm synthetic --noop-only --rounds 1

Alternate such runs with plain ones, in ABBA order (this VM's speed drifts), and compare pairs.
"""

import os
import sys

_root = os.environ.get("EVOFARM_ROOT")
if _root:
    for _name, _finder in list(sys.modules.items()):  # the editable install's finder, loaded by its .pth
        if _name.startswith("__editable___evofarm") and "evofarm" in getattr(_finder, "MAPPING", {}):
            _here = os.path.dirname(_finder.MAPPING["evofarm"])  # the checkout installed
            for _key, _path in list(_finder.MAPPING.items()):
                _finder.MAPPING[_key] = _path.replace(_here, os.path.abspath(_root), 1)
