"""A ROS install resolves what the code needs: every package.xml declares what its Python code
imports (rosdep keys), and docker/Dockerfile installs every Python package the nodes import."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import yaml
from mts_bringup.package_deps import THIRD_PARTY, check, imports, manifest

WS = Path(__file__).resolve().parents[2]
PYTHON_PACKAGES = [WS / "src/mts_core", WS / "src/mts_nodes", WS / "mts_bringup"]
WORKSPACE = {manifest(p)[0] for p in PYTHON_PACKAGES} | {"mts_interfaces"}
# keys of THIRD_PARTY that rosdistro's rosdep/python.yaml defines (checked against rosdistro of
# 2026-08); every other key must be defined in docker/rosdep.yaml
ROSDISTRO_KEYS = {"python3-numpy", "python3-scipy", "python3-yaml", "python3-matplotlib", "python3-numba",
                  "mcap-ros2-support", "python3-argcomplete"}  # fmt: skip


@pytest.mark.parametrize("pkg", PYTHON_PACKAGES, ids=lambda p: p.name)
def test_package_xml_declares_every_import_of_the_package(pkg: Path) -> None:
    problems = check(pkg, WORKSPACE)
    assert not problems, "\n".join(map(str, problems))


def _fixture_package(root: Path, declared: list[str]) -> Path:
    pkg = root / "demo_pkg"
    (pkg / "demo_pkg").mkdir(parents=True)
    deps = "".join(f"  <exec_depend>{d}</exec_depend>\n" for d in declared)
    (pkg / "package.xml").write_text(
        f'<?xml version="1.0"?>\n<package format="3">\n  <name>demo_pkg</name>\n{deps}</package>\n'
    )
    (pkg / "demo_pkg" / "__init__.py").write_text("")
    (pkg / "demo_pkg" / "mod.py").write_text(
        "import os\nimport numpy as np\nfrom demo_pkg import helpers\n\n\ndef f():\n    import yaml\n    return yaml\n"
    )
    (pkg / "demo_pkg" / "helpers.py").write_text("from std_msgs.msg import String\n")
    (pkg / "setup.py").write_text("from setuptools import setup\n")
    return pkg


def test_the_check_names_an_undeclared_import_with_file_line_and_the_missing_key(tmp_path: Path) -> None:
    pkg = _fixture_package(tmp_path, ["python3-numpy"])
    problems = check(pkg)
    msgs = sorted(str(p) for p in problems)
    assert len(msgs) == 2, msgs
    assert msgs[0].endswith(
        "helpers.py:1: imports std_msgs: package.xml of demo_pkg lacks <exec_depend>std_msgs</exec_depend>"
    )
    assert msgs[1].endswith(
        "mod.py:7: imports yaml: package.xml of demo_pkg lacks <exec_depend>python3-yaml</exec_depend>"
    )
    # declared, the same package passes; the standard library, its own modules and setup.py need nothing
    assert check(_fixture_package(tmp_path / "ok", ["python3-numpy", "python3-yaml", "std_msgs"])) == []


def test_an_import_with_no_known_rosdep_key_is_reported(tmp_path: Path) -> None:
    pkg = _fixture_package(tmp_path, ["python3-numpy", "python3-yaml", "std_msgs"])
    (pkg / "demo_pkg" / "extra.py").write_text("import not_a_known_module_xyz\n")
    (problem,) = check(pkg)
    assert "imports not_a_known_module_xyz: no rosdep key known" in str(problem)


def test_every_rosdep_key_is_rosdistros_or_defined_in_docker_rosdep_yaml() -> None:
    local = yaml.safe_load((WS / "docker/rosdep.yaml").read_text())
    for mod, dep in THIRD_PARTY.items():
        assert dep.key in ROSDISTRO_KEYS or dep.key in local, (
            f"{mod}: rosdep key {dep.key} is defined nowhere"
        )
        if dep.key.endswith("-pip") and dep.key in local:
            for distro in ("debian", "ubuntu"):
                assert local[dep.key][distro] == {"pip": {"packages": [dep.pip]}}, dep.key


def _dockerfile_installs() -> tuple[set[str], set[str], list[str]]:
    """(apt packages, pip distributions, rosdep install commands) of docker/Dockerfile's RUN lines."""
    text = (WS / "docker/Dockerfile").read_text()
    logical = re.sub(
        r"\\\n", " ", "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))
    )
    apt: set[str] = set()
    pip: set[str] = set()
    rosdep = []
    for line in logical.splitlines():
        if not line.startswith("RUN "):
            continue
        for cmd in re.split(r"&&|;", line[4:]):
            words = shlex.split(cmd)
            if words[:2] == ["apt-get", "install"]:
                apt |= {w for w in words[2:] if not w.startswith("-")}
            elif len(words) > 2 and words[0] in ("pip", "pip3") and words[1] == "install":
                pip |= {re.split(r"[=<>!~\[]", w)[0].lower() for w in words[2:] if not w.startswith("-")}
            elif words[:2] == ["rosdep", "install"]:
                rosdep.append(cmd)
    return apt, pip, rosdep


def test_dockerfile_installs_every_python_package_the_nodes_import() -> None:
    apt, pip, rosdep = _dockerfile_installs()
    missing = []
    for pkg in PYTHON_PACKAGES:
        for imp in imports(pkg):
            dep = THIRD_PARTY.get(imp.module)
            if dep is not None and dep.pip.lower() not in pip and dep.apt not in apt:
                missing.append(f"{imp.file.relative_to(WS)}:{imp.line}: {imp.module} ({dep.pip} / {dep.apt})")
    assert not missing, "docker/Dockerfile installs neither the pip nor the apt package of:\n" + "\n".join(
        missing
    )
    # the ROS packages come from the package.xml files (checked above) through rosdep
    assert len(rosdep) == 1 and "--from-paths mts_interfaces src mts_bringup" in rosdep[0], rosdep
    # pinned: each pip install names the version of requirements.lock
    lock = dict(
        line.lower().split("==")
        for line in (WS / "requirements.lock").read_text().splitlines()
        if "==" in line
    )
    text = (WS / "docker/Dockerfile").read_text()
    # except what the image keeps at the versions `mts test`'s third pass tests (IMAGE_VERSIONS)
    from mts_bringup.cli.test import IMAGE_VERSIONS

    image = dict(v.lower().split("==") for v in IMAGE_VERSIONS)
    for dist in pip:
        want = image.get(dist, lock[dist])
        assert f"{dist}=={want}" in text.lower(), f"{dist} is not pinned at {want}"
    for dist in set(image) - set(pip):  # the distribution's own: apt, not pip
        assert f"python3-{dist}" in text, f"{dist}: the image should take noble's python3-{dist}"
    # PEP 668: pip may install into the system (rosdep's pip keys too), and the rosdep layer is
    # built from the manifests alone (an edit of the sources does not rerun it)
    rosdep_at = text.index("rosdep install")
    assert 0 <= text.find("ENV PIP_BREAK_SYSTEM_PACKAGES=1") < rosdep_at
    for xml in ("mts_interfaces/package.xml", "src/mts_core/package.xml", "src/mts_nodes/package.xml",
                "mts_bringup/package.xml"):  # fmt: skip
        assert 0 <= text.find(f"COPY {xml}") < rosdep_at, xml
    assert text.find("COPY src ./src") > rosdep_at and text.find("COPY mts_bringup ./mts_bringup") > rosdep_at
    assert (WS / ".dockerignore").is_file()
    ignored = (WS / ".dockerignore").read_text().split()
    assert {".venv", "build", "install", "log", ".git"} <= set(ignored)
