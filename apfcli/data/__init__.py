"""Data shipped inside the package: the bundled showcase scenario that `apf run` uses with no argument."""
