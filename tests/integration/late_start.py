"""``late_start.py SECONDS PROGRAM ARGS...``: exec PROGRAM after SECONDS, as a process that a
loaded machine is slow to start (the rig tests' late viewer)."""
import os
import sys
import time

time.sleep(float(sys.argv[1]))
os.execvp(sys.argv[2], sys.argv[2:])
