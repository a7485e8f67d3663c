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

from glob import glob

from setuptools import find_packages, setup

package_name = 'joint_limits_qp'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf') + glob('urdf/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    # The runtime dependencies come from package.xml (rosdep) on a ROS machine and from
    # requirements.txt elsewhere: listing PyPI names here would make the console scripts
    # refuse to start next to apt's pinocchio, which does not register as 'pin'.
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='joint_limits_qp maintainers',
    maintainer_email='maintainers@joint-limits-qp.dev',
    description='Joint-limit-safe QP resolved-acceleration control for the UR5e.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'joint_limits_qp = joint_limits_qp.cli:main',
            'controller = joint_limits_qp.ros.controller_node:main',
            'fake_hardware = joint_limits_qp.ros.fake_hardware_node:main',
            'pick_and_place = joint_limits_qp.ros.pick_and_place_node:main',
            'robot_description = joint_limits_qp.ros.description_node:main',
        ],
    },
)
