"""Build glue that pyproject.toml cannot express: the repository's top-level `conf/` and `data/`
travel in the wheel as package data under `hevems_cli/_shipped/` (found by hevems_cli/paths.py), and
the stage layer's folder `pipelines/` is installed as the package `hevems_pipelines` (a top-level
`pipelines` would clash with the unrelated distribution of that name on the package index).

Metadata, dependencies and extras are in pyproject.toml; only the package layout is here, because
`[tool.setuptools.packages.find]` cannot map a folder outside the package into it.
"""

from setuptools import find_packages, setup

# package name in the wheel -> folder in the repository
SHIPPED = {"hevems_cli._shipped.conf": "conf", "hevems_cli._shipped.data": "data"}
STAGES = {"hevems_pipelines": "pipelines"}

setup(
    # hydra_plugins.hev_optuna_sweeper: `hydra/sweeper=optuna` (Hydra finds plugins in that namespace)
    packages=find_packages(include=["hevems_cli", "hevems_cli.*"]) + ["hydra_plugins.hev_optuna_sweeper"]
    + list(STAGES) + list(SHIPPED),
    package_dir={**STAGES, **SHIPPED},
    package_data={name: ["**/*"] for name in SHIPPED},
    include_package_data=False,
)
