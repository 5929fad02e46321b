"""Echo for the deploy bench's hop latency: republishes every message on PING_<X>
as PONG_<X> at once. Run as: python -m hhr.rig.lcm_echo X [LCM_URL]."""
import sys

import lcm

from hhr.process import Process

tag = sys.argv[1]
lc = lcm.LCM(sys.argv[2] if len(sys.argv) > 2 else None)
lc.subscribe(f"PING_{tag}", lambda ch, data: lc.publish(f"PONG_{tag}", data))
proc = Process("lcm echo")
proc.install_stop_handlers()
while not proc.stopped:
    try:
        lc.handle_timeout(100)
    except OSError:
        pass
