"""setuptools hook of the gestyle package (the rest is in pyproject.toml):
build_py generates the gRPC stubs into the built package (gestyle/_proto),
or into the source tree for an editable install."""

import os
import sys

from setuptools import setup
from setuptools.command.build_py import build_py

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import gestyle_stubs  # noqa: E402


class BuildWithStubs(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            out = os.path.join(os.path.dirname(os.path.abspath(__file__)),
                               "gestyle", "_proto")
        else:
            out = os.path.join(self.build_lib, "gestyle", "_proto")
        try:
            self._stubs = gestyle_stubs.generate(out)
        except RuntimeError as e:
            raise SystemExit(str(e)) from None

    def get_outputs(self, include_bytecode=1):
        outputs = super().get_outputs(include_bytecode)
        return outputs + [p for p in getattr(self, "_stubs", [])
                          if p not in outputs]


setup(cmdclass={"build_py": BuildWithStubs})
