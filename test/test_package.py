# Copyright 2026 The joint_limits_qp Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The package's shape: ament_python metadata, the ROS-free core, the linters that agree."""

import ast
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'joint_limits_qp'


def test_package_xml_parses_as_ament_python():
    catkin_pkg = pytest.importorskip('catkin_pkg.package')
    package = catkin_pkg.parse_package(str(ROOT / 'package.xml'))
    assert package.name == 'joint_limits_qp'
    assert package.package_format == 3
    assert package.get_build_type() == 'ament_python'
    exec_depends = {d.name for d in package.exec_depends}
    for name in ('rclpy', 'sensor_msgs', 'geometry_msgs', 'std_msgs', 'pinocchio',
                 'proxsuite', 'python3-numpy', 'mcap-ros2-support'):
        assert name in exec_depends, name
    test_depends = {d.name for d in package.test_depends}
    for name in ('ament_copyright', 'ament_flake8', 'ament_pep257', 'python3-pytest'):
        assert name in test_depends, name


def test_setup_installs_marker_launch_config_urdf_and_nodes():
    tree = ast.parse((ROOT / 'setup.py').read_text())
    text = ast.unparse(tree)
    assert "find_packages(exclude=['test', 'test.*'])" in text
    for needle in ("'resource/' + package_name", "'config/*.yaml'", "'urdf/*.urdf'",
                   "'launch/*.launch.py'", 'controller = joint_limits_qp.ros.controller_node:main',
                   'fake_hardware = joint_limits_qp.ros.fake_hardware_node:main'):
        assert needle in text, needle
    assert (ROOT / 'resource' / 'joint_limits_qp').is_file()
    cfg = (ROOT / 'setup.cfg').read_text()
    assert 'script_dir=$base/lib/joint_limits_qp' in cfg
    assert 'install_scripts=$base/lib/joint_limits_qp' in cfg


def test_core_imports_without_rclpy():
    """Everything outside joint_limits_qp/ros imports in a process where rclpy cannot."""
    modules = sorted(
        '.'.join(path.relative_to(ROOT).with_suffix('').parts)
        for path in PACKAGE.rglob('*.py')
        if 'ros' not in path.relative_to(PACKAGE).parts and path.name != '__main__.py')
    code = (
        'import sys, importlib\n'
        'class Block:\n'
        '    def find_spec(self, name, path=None, target=None):\n'
        "        if name.split('.')[0] in ('rclpy', 'launch', 'launch_ros'):\n"
        "            raise ImportError('blocked: ' + name)\n"
        'sys.meta_path.insert(0, Block())\n'
        f'for m in {modules!r}:\n'
        '    importlib.import_module(m)\n')
    result = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                            text=True)
    assert result.returncode == 0, result.stderr


def test_no_rclpy_import_outside_ros_subpackage():
    for path in PACKAGE.rglob('*.py'):
        if 'ros' in path.relative_to(PACKAGE).parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            assert not any(n.split('.')[0] == 'rclpy' for n in names), path


def test_every_source_file_carries_the_license_header():
    header = (ROOT / 'scripts' / 'header.txt').read_text().splitlines()[2]
    sources = [p for p in ROOT.glob('**/*.py') if '.venv' not in p.parts[len(ROOT.parts):][0]
               and not p.name.startswith('_') and p.name != 'setup.py']
    assert sources
    missing = [str(p.relative_to(ROOT)) for p in sources if header not in p.read_text()]
    assert not missing


@pytest.mark.skipif(shutil.which('ruff') is None and not (Path(sys.executable).parent / 'ruff')
                    .exists(), reason='ruff is not installed')
def test_ruff_is_clean():
    ruff = shutil.which('ruff') or str(Path(sys.executable).parent / 'ruff')
    result = subprocess.run([ruff, 'check', '--no-cache', str(ROOT)], cwd=ROOT,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
