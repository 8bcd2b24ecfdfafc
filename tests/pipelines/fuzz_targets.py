"""A stand-in entry point for the fuzz runner's own tests: ``main([behaviour])`` does what it is told."""

import os
import signal
import sys
import time

from pipelines.errors import PipelineError


def main(argv=None):
    what = (argv or ["ok"])[0]
    if what == "ok":
        print("done")
    elif what == "warn":
        print("warning: the input is cut short; here is what it held", file=sys.stderr)
    elif what == "user":
        raise PipelineError("bad value 'x'; valid: a, b")
    elif what == "two-lines":
        print("decoder: something went wrong", file=sys.stderr)
        raise PipelineError("cannot read 'x'")
    elif what == "c-noise":  # written by "C code": straight to the descriptor
        os.write(2, b"libfoo: complaint\n")
        raise PipelineError("cannot read 'x'")
    elif what == "traceback":
        return {}["missing"]
    elif what == "hang":
        time.sleep(3600)
    elif what == "crash":
        os.kill(os.getpid(), signal.SIGSEGV)
    elif what == "tmp":
        with open("result.json.tmp", "w") as f:
            f.write("{")
    elif what == "exit3":
        return 3
    elif what == "usage":
        sys.exit(2)
    return 0
