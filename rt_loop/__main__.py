"""``python -m rt_loop``: the loop process's entry (``lgpc loop``, ``lgpc valves-off``)."""

import sys

from rt_loop.daemon.main import main

if __name__ == "__main__":
    sys.exit(main())
