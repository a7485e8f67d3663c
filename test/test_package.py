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
import configparser
from importlib import metadata
import json
from pathlib import Path
import shutil
import subprocess
import sys
from xml.etree import ElementTree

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


#: What ``setup.py`` passes to ``setup()``, printed as JSON by running it with ``setup`` replaced.
SETUP_PROBE = """
import json, sys, setuptools
captured = {}
setuptools.setup = lambda **kwargs: captured.update(kwargs)
sys.argv = ['setup.py']
exec(compile(open('setup.py').read(), 'setup.py', 'exec'), {'__name__': '__main__'})
print(json.dumps({k: captured[k] for k in ('name', 'packages', 'data_files', 'entry_points')}))
"""

#: The console scripts: the ROS 2 executables (``ros2 run joint_limits_qp NAME``) and the CLI.
CONSOLE_SCRIPTS = {
    'joint_limits_qp': 'joint_limits_qp.cli:main',
    'controller': 'joint_limits_qp.ros.controller_node:main',
    'fake_hardware': 'joint_limits_qp.ros.fake_hardware_node:main',
    'pick_and_place': 'joint_limits_qp.ros.pick_and_place_node:main',
    'robot_description': 'joint_limits_qp.ros.description_node:main',
}


def setup_arguments():
    done = subprocess.run([sys.executable, '-c', SETUP_PROBE], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def defines_main(target):
    """Whether ``module:function`` names a function of a source file of this tree."""
    module, _, function = target.partition(':')
    path = ROOT.joinpath(*module.split('.')).with_suffix('.py')
    tree = ast.parse(path.read_text())
    return any(isinstance(node, ast.FunctionDef) and node.name == function for node in tree.body)


def test_setup_installs_marker_launch_config_urdf_and_nodes():
    arguments = setup_arguments()
    assert arguments['name'] == 'joint_limits_qp'
    packages = set(arguments['packages'])
    expected = {'.'.join(path.parent.relative_to(ROOT).parts)
                for path in PACKAGE.rglob('__init__.py')}
    assert packages == expected and not any(p.startswith('test') for p in packages)
    installed = {folder: sorted(files) for folder, files in arguments['data_files']}
    share = 'share/joint_limits_qp'
    assert installed['share/ament_index/resource_index/packages'] == ['resource/joint_limits_qp']
    assert (ROOT / 'resource' / 'joint_limits_qp').is_file()
    assert installed[share] == ['package.xml']
    for folder, patterns in (('config', ('*.yaml',)), ('urdf', ('*.urdf', '*.yaml')),
                             ('launch', ('*.launch.py',))):
        files = sorted(str(f.relative_to(ROOT)) for pattern in patterns
                       for f in (ROOT / folder).glob(pattern))
        assert files and installed[f'{share}/{folder}'] == files, folder
    assert 'urdf/ur5e_collision.yaml' in installed[f'{share}/urdf']
    assert 'config/ur5e.yaml' in installed[f'{share}/config']
    scripts = dict(line.replace(' ', '').split('=')
                   for line in arguments['entry_points']['console_scripts'])
    assert scripts == CONSOLE_SCRIPTS
    for name, target in scripts.items():
        assert defines_main(target), (name, target)
    # ros2 run looks for the executables in lib/<package>.
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / 'setup.cfg')
    assert cfg['develop']['script_dir'] == '$base/lib/joint_limits_qp'
    assert cfg['install']['install_scripts'] == '$base/lib/joint_limits_qp'


def test_the_installed_entry_points_are_those_of_setup_py():
    try:
        distribution = metadata.distribution('joint_limits_qp')
    except metadata.PackageNotFoundError:
        pytest.skip('joint_limits_qp is not installed')
    source = json.loads(distribution.read_text('direct_url.json') or '{}').get('url', '')
    if source.startswith('file://') and Path(source[len('file://'):]).resolve() != ROOT:
        pytest.skip(f'installed from another checkout ({source}): its setup.py, not this one')
    installed = {e.name: e.value for e in distribution.entry_points
                 if e.group == 'console_scripts'}
    assert installed == CONSOLE_SCRIPTS
    main = next(e for e in distribution.entry_points if e.name == 'joint_limits_qp').load()
    from joint_limits_qp import cli
    assert main is cli.main


#: The dependency (package.xml key) of each module the package imports unconditionally.
DEPENDENCY_OF = {
    'ament_index_python': 'ament_index_python', 'diagnostic_msgs': 'diagnostic_msgs',
    'builtin_interfaces': 'builtin_interfaces', 'geometry_msgs': 'geometry_msgs',
    'launch': 'launch', 'launch_ros': 'launch_ros', 'lifecycle_msgs': 'lifecycle_msgs',
    'matplotlib': 'python3-matplotlib', 'mcap': 'mcap-ros2-support',
    'mcap_ros2': 'mcap-ros2-support', 'numpy': 'python3-numpy', 'pinocchio': 'pinocchio',
    'proxsuite': 'proxsuite', 'rcl_interfaces': 'rcl_interfaces', 'rclpy': 'rclpy',
    'sensor_msgs': 'sensor_msgs', 'std_msgs': 'std_msgs', 'yaml': 'python3-yaml',
    'trajectory_msgs': 'trajectory_msgs',
    # Imported directly, declared through the package that requires them: mcap's codecs, and
    # the message introspection that comes with rclpy.
    'lz4': 'mcap-ros2-support', 'zstandard': 'mcap-ros2-support', 'rosidl_parser': 'rclpy',
    'coal': 'pinocchio',     # pinocchio's collision library (hpp-fcl's successor)
}


def _catches_import_errors(handler):
    text = ast.unparse(handler.type) if handler.type is not None else 'BaseException'
    return any(name in text for name in ('ImportError', 'ModuleNotFoundError', 'Exception'))


def _optional(tree):
    """The nodes inside ``try: ... except ImportError`` (the optional extras' imports)."""
    optional = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try) and any(map(_catches_import_errors, node.handlers)):
            optional.update(id(sub) for stmt in node.body for sub in ast.walk(stmt))
    return optional


def imported_modules():
    """``{top-level module: first file}`` of the non-stdlib modules imported unconditionally."""
    found = {}
    sources = sorted(PACKAGE.rglob('*.py')) + sorted((ROOT / 'launch').glob('*.py'))
    for path in sources:
        tree = ast.parse(path.read_text())
        optional = _optional(tree)
        for node in ast.walk(tree):
            if id(node) in optional:
                continue
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top != 'joint_limits_qp':
                    found.setdefault(top, str(path.relative_to(ROOT)))
    return found


def test_every_import_is_a_declared_dependency():
    tree = ElementTree.parse(ROOT / 'package.xml')
    declared = {e.text.strip() for e in tree.getroot()
                if e.tag in ('depend', 'exec_depend', 'build_export_depend')}
    assert 'python3-matplotlib' in declared      # every figure needs it
    imported = imported_modules()
    assert {'numpy', 'pinocchio', 'proxsuite', 'rclpy', 'yaml'} <= set(imported)
    unknown = {m: f for m, f in imported.items() if m not in DEPENDENCY_OF}
    assert not unknown, f'imports without a known package.xml key: {unknown}'
    missing = {m: DEPENDENCY_OF[m] for m in imported if DEPENDENCY_OF[m] not in declared}
    assert not missing, f'package.xml lacks {missing}'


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
