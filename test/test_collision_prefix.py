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

"""The collision model on a description with the UR driver's tf_prefix (``ur_shoulder_link``)."""

from joint_limits_qp.config import config_from_parameters, load_config
from joint_limits_qp.constraints import CollisionDistance
from joint_limits_qp.constraints.collision import load_collision_model, prefix_links
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.errors import ConfigError, InvalidParameterError
import numpy as np
import pinocchio as pin
import pytest
from test_config import DOCUMENT, prefixed_urdf

PREFIXED = pin.buildModelFromXML(prefixed_urdf('ur_'))
PARAMETERS = dict(DOCUMENT['controller']['ros__parameters'], tf_prefix='ur_',
                  **{'collision.enabled': True})


def test_the_prefix_goes_on_the_links_and_their_pairs_not_on_the_obstacles():
    plain = load_collision_model()
    geometry = prefix_links(plain, 'ur_')
    assert sorted(geometry.links) == sorted('ur_' + name for name in plain.links)
    assert geometry.links['ur_forearm_link'].name == 'ur_forearm_link'
    assert geometry.obstacles.keys() == plain.obstacles.keys()
    assert ('ur_forearm_link', 'box') in geometry.pairs
    assert ('ur_wrist_2_link', 'ur_upper_arm_link') in geometry.pairs
    assert len(geometry.pairs) == len(plain.pairs)
    assert prefix_links(plain, '') is plain


def test_a_prefixed_link_named_like_an_obstacle_is_refused():
    plain = load_collision_model()
    clash = plain._replace(obstacles={**plain.obstacles, 'ur_forearm_link':
                                      plain.obstacles['box']})
    with pytest.raises(InvalidParameterError, match="names both a link and an obstacle: "
                                                    r"\['ur_forearm_link'\]"):
        prefix_links(clash, 'ur_')


def test_the_configuration_builds_the_collision_rows_on_a_prefixed_description():
    config = config_from_parameters(PARAMETERS, model=PREFIXED)
    assert config.collision.tf_prefix == 'ur_'
    loop = ControlLoop.from_config(config, model=config.model)
    (collision,) = [c for c in loop.constraints if isinstance(c, CollisionDistance)]
    assert 'collision/ur_forearm_link-pedestal' in collision.labels
    # The same distances as the unprefixed model's, configuration for configuration.
    plain_config = load_config(None, ['collision.enabled=true'])
    plain = plain_config.collision.build(plain_config.model, plain_config.dt)
    rng = np.random.default_rng(3)
    for q in rng.uniform(config.limits.q_min, config.limits.q_max, size=(20, 6)):
        np.testing.assert_allclose(collision.distances(q), plain.distances(q), atol=1e-12)
    # And the rows of a step.
    q = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.1])
    dq = np.full(6, 0.2)
    rows = collision.rows(q, dq, config.model.kinematics(q, dq))
    expected = plain.rows(q, dq, plain_config.model.kinematics(q, dq))
    np.testing.assert_allclose(rows.upper, expected.upper, atol=1e-9)
    np.testing.assert_allclose(rows.matrix, expected.matrix, atol=1e-12)


def test_a_prefixed_description_without_the_prefix_is_refused_naming_it():
    # tf_prefix names the joints too: a wrong one fails there first; the collision model's
    # own names are checked against the description with the configured prefix.
    text = prefixed_urdf('ur_').replace('"ur_forearm_link"', '"ur_forearm"')
    with pytest.raises(ConfigError, match=r"collision.*: .*link 'ur_forearm_link' is not a frame"
                                          r".*\(tf_prefix 'ur_'\)"):
        config_from_parameters(PARAMETERS, model=pin.buildModelFromXML(text))
