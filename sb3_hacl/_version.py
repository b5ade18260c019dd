"""The package version, read from ``version.txt`` (the one place it is written)."""

from importlib import resources


def package_version() -> str:
    return resources.files("sb3_hacl").joinpath("version.txt").read_text().strip()
