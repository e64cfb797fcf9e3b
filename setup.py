"""Package discovery for the checkout's layout; everything else is in pyproject.toml.

``pidm_bench/`` holds the harness, while the built-in methods (``methods/``) and the frozen
test sets (``datasets/``) sit at the root and install as ``pidm_bench.methods`` and
``pidm_bench.datasets``, so that no top-level ``methods`` package lands in site-packages."""

from setuptools import find_packages, setup

FOLDERS = {"pidm_bench.methods": "methods", "pidm_bench.datasets": "datasets"}

packages = find_packages(include=["pidm_bench", "pidm_bench.*"])
for package, folder in FOLDERS.items():
    packages += [package, *(f"{package}.{sub}" for sub in find_packages(folder))]

setup(packages=packages, package_dir=FOLDERS)
