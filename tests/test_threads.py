"""The thread rule of ship-gym's own processes: one thread per numerical library, unless the user set a count."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

from ship_gym.threads import THREAD_VARIABLES

PROBE = textwrap.dedent("""
    import json, os
    import numpy, scipy.linalg
    from threadpoolctl import threadpool_info
    from ship_gym.threads import THREAD_VARIABLES, as_ship_gym_process

    before = {d["filepath"]: d["num_threads"] for d in threadpool_info()}
    took = as_ship_gym_process()
    after = {d["filepath"]: d["num_threads"] for d in threadpool_info()}
    child = {d["filepath"]: d["num_threads"] for d in json.loads(os.popen(
        "python -c 'import json, numpy, scipy.linalg; from threadpoolctl import threadpool_info; "
        "print(json.dumps(threadpool_info()))'").read())}
    print(json.dumps({"took": took, "before": before, "after": after, "child": child,
                      "env": {k: os.environ.get(k) for k in THREAD_VARIABLES}}))
""")


def probe(**env_vars) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    env.update(env_vars)
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout)


def test_as_ship_gym_process_limits_this_process_and_the_ones_it_starts():
    seen = probe()
    assert seen["took"] is True
    assert seen["env"] == {k: "1" for k in THREAD_VARIABLES}
    assert seen["after"] and set(seen["after"].values()) == {1}  # numpy's and scipy's BLAS, loaded before
    assert seen["child"] and set(seen["child"].values()) == {1}  # a new interpreter reads the variables
    if os.cpu_count() > 1:
        assert max(seen["before"].values()) > 1  # the libraries' default: a thread per core


def test_a_thread_count_the_user_set_is_kept():
    seen = probe(OPENBLAS_NUM_THREADS="2")
    assert seen["took"] is False
    assert seen["env"] == {"OMP_NUM_THREADS": None, "OPENBLAS_NUM_THREADS": "2", "MKL_NUM_THREADS": None}
    assert seen["after"] == seen["before"]
