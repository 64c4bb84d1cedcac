"""Write the type stub mmnav/_core.pyi of a freshly built extension module.

Usage: python stubgen.py MODULE_FILE OUTPUT_DIR

The module is loaded from MODULE_FILE under its real name, mmnav._core, so
the stub names its types as users import them.  Loading it by path keeps
python/mmnav/__init__.py and any installed mmnav out of the way: an editable
install's import hook would otherwise hand over the stale _core in
site-packages.  Any warning or error of pybind11-stubgen (a signature that is
not valid Python, e.g. a default argument without a Python repr) fails the
run, so a stub never silently degrades to '...' or Any.
"""

import importlib.util
import logging
import os
import sys
import tempfile
import types

import pybind11_stubgen

MODULE = "mmnav._core"


class _Count(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.count = 0

    def emit(self, record: logging.LogRecord) -> None:
        self.count += 1


def _load(path: str) -> None:
    package = types.ModuleType("mmnav")
    package.__path__ = []
    sys.modules["mmnav"] = package
    spec = importlib.util.spec_from_file_location(MODULE, path)
    if spec is None or spec.loader is None:
        sys.exit(f"stubgen.py: cannot load {path} as {MODULE}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[MODULE] = module
    spec.loader.exec_module(module)


def _generate(output_dir: str) -> None:
    count = _Count()
    logging.getLogger("pybind11_stubgen").addHandler(count)
    with tempfile.TemporaryDirectory(dir=output_dir) as scratch:
        pybind11_stubgen.main(["--exit-code", "--numpy-array-use-type-var", "-o", scratch, MODULE])
        if count.count:
            sys.exit(f"stubgen.py: pybind11-stubgen reported {count.count} problem(s) in {MODULE} (above); "
                     "fix the signatures in bindings/ (docs/typing.md)")
        target = os.path.join(output_dir, "mmnav")
        os.makedirs(target, exist_ok=True)
        os.replace(os.path.join(scratch, "mmnav", "_core.pyi"), os.path.join(target, "_core.pyi"))


def main() -> None:
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    path, output_dir = sys.argv[1:]
    _load(path)
    os.makedirs(output_dir, exist_ok=True)
    _generate(output_dir)

if __name__ == "__main__":
    main()
