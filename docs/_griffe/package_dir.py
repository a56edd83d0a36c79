"""Griffe extensions: the folders setuptools installs inside perch_gym, and plain Sphinx roles.

``pyproject.toml`` maps ``perch_gym.baselines``, ``perch_gym.train`` and
``perch_gym.envs_assets`` to the top-level folders ``baselines/``, ``train/``
and ``envs_assets/`` (``[tool.setuptools.package-dir]``). Griffe reads the
source tree, where ``perch_gym/`` has no such subfolders, so on its own it
cannot find ``perch_gym.baselines``. This extension loads each mapped folder
and attaches it to the ``perch_gym`` package under its installed name, so the
API pages show the names users import.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

import griffe

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the docs extra installs tomli
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[2]


def mapped_folders(pyproject: Path = ROOT / "pyproject.toml") -> dict[str, Path]:
    """Installed dotted name -> source folder, from setuptools' ``package-dir`` table."""
    table = tomllib.loads(pyproject.read_text())["tool"]["setuptools"].get("package-dir", {})
    folders = {name: ROOT / folder for name, folder in table.items()}
    return {name: folder for name, folder in folders.items() if (folder / "__init__.py").is_file()}


class PackageDirExtension(griffe.Extension):
    """Attach each ``package-dir`` folder to its parent package under its installed name."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        """After ``perch_gym`` loads, load ``baselines/`` etc. and hang them under it."""
        for dotted, folder in mapped_folders().items():
            parent_name, _, name = dotted.rpartition(".")
            if parent_name != pkg.path or name in pkg.members:
                continue
            module = loader.load(folder, try_relative_path=True)
            loader.modules_collection.members.pop(folder.name, None)
            pkg.set_member(name, module)


# A Sphinx cross-reference role in a docstring: :func:`name`, :class:`~pkg.Name`, ...
SPHINX_ROLE = re.compile(
    r":(?:py:)?(?:class|func|meth|mod|attr|data|exc|obj|const):`~?([^`<]+?)(?:\s*<[^>]*>)?`"
)


def plain_roles(text: str) -> str:
    """``text`` with each Sphinx role shown as inline code of its target (a ``~`` keeps the last name)."""

    def code(match: re.Match) -> str:
        whole = match.group(0)
        target = match.group(1).strip()
        return f"`{target.rsplit('.', 1)[-1]}`" if ":`~" in whole else f"`{target}`"

    return SPHINX_ROLE.sub(code, text)


class SphinxRolesExtension(griffe.Extension):
    """Show the docstrings' Sphinx roles (written for Python's help and IDEs) as inline code on the site.

    mkdocstrings renders Markdown; a raw ``:func:`x``` would reach the page as it is written.
    """

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        """Rewrite the roles of every object's docstring as it is loaded."""
        if obj.docstring is not None:
            obj.docstring.value = plain_roles(obj.docstring.value)
