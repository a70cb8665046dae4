import faulthandler
import signal
import sys

from mts_bringup.cli import main

# `kill -USR1 PID` prints every thread's stack on stderr (in C: even inside a blocked rclpy
# call), as the node processes do (mts_nodes.framework.process); tests/graph.mts sends it to
# a command that overran its timeout before killing it
faulthandler.register(signal.SIGUSR1, all_threads=True)

sys.exit(main())
