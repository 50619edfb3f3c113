#!/usr/bin/env python3
"""The benchmark suite is the eyehand_bench package (console script ``eyehand_bench``); this path still runs it."""
import sys

from eyehand_bench.cli import main

sys.exit(main())
