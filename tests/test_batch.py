"""Many simulations stepped together: the same answer as one at a time, on any threads."""

import numpy as np
import pytest

import springmesh as sm
from springmesh import engines
from springmesh.batch import Batch
from springmesh.errors import ParameterError
from springmesh.scene import Box, Scene


def scenes():
    top = sm.grid((4, 4), size=(4, 4))
    return [Scene(top, sm.Material(k=k), (Box(edge=1.0, mass=1.0),)) for k in (5.0, 10.0, 20.0)]


@pytest.mark.parametrize("workers", [1, 2])
def test_a_batch_steps_each_scene_as_it_would_alone(workers):
    with Batch(scenes(), "msd", workers=workers) as batch:
        assert len(batch) == 3 and batch.workers == min(workers, 3)
        batch.step(40)
        got = batch.states()
    for scene, state in zip(scenes(), got, strict=True):
        alone = engines.build(scene, "msd")
        alone.step(40)
        np.testing.assert_array_equal(state.node_positions, alone.state().node_positions)
        np.testing.assert_array_equal(state.object_poses, alone.state().object_poses)
    assert got[0].node_positions[:, 2].min() < got[2].node_positions[:, 2].min()  # softer sags


def test_bad_batches_are_refused_by_name():
    with pytest.raises(ParameterError, match="scenes"):
        Batch([], "msd")
    with pytest.raises(ParameterError, match="workers"):
        Batch(scenes(), "msd", workers=0)
    with Batch(scenes()[:1], "msd", workers=1) as batch, pytest.raises(ParameterError, match="n"):
        batch.step(-1)
