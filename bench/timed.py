"""Runs a command and prints its wall time in seconds (3 decimals) and its peak memory (max
RSS, KiB), for bench/eval_vs_evo.sh: GNU time's `%e` has only centiseconds, and truncates them,
which at 0.19 s is a 5 % step. The time runs from the start of the child to its end (Python's
own start is outside it); the memory is the child's getrusage maximum, as GNU time's `%M`.

usage: python3 bench/timed.py OUT ERR COMMAND...   (COMMAND's stdout to OUT, stderr to ERR)
"""

import resource
import subprocess
import sys
import time

out, err, command = sys.argv[1], sys.argv[2], sys.argv[3:]
with open(out, "wb") as o, open(err, "wb") as e:
    start = time.perf_counter()
    subprocess.run(command, stdout=o, stderr=e, check=False)
    seconds = time.perf_counter() - start
print(f"{seconds:.3f} {resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}")
