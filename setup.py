"""Build glue that pyproject.toml cannot express: the repository's top-level `conf/` and `data/`
travel in the wheel as package data under `hevems_cli/_shipped/` (found by hevems_cli/paths.py).

Metadata, dependencies and extras are in pyproject.toml; only the package layout is here, because
`[tool.setuptools.packages.find]` cannot map a folder outside the package into it.
"""

from setuptools import find_packages, setup

# package name in the wheel -> folder in the repository
SHIPPED = {"hevems_cli._shipped.conf": "conf", "hevems_cli._shipped.data": "data"}

setup(
    packages=find_packages(include=["hevems_cli", "hevems_cli.*", "pipelines", "pipelines.*"]) + list(SHIPPED),
    package_dir=SHIPPED,
    package_data={name: ["**/*"] for name in SHIPPED},
    include_package_data=False,
)
