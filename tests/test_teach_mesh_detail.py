"""The drawn Jaco's lower-detail meshes (study.teach.geometry.cluster_mesh) keep the arm's shape."""

import numpy as np


def test_clustered_jaco_meshes_stay_within_one_cell_of_the_model():
    from scipy.spatial import cKDTree

    from ckf import scenes
    from study.teach import geometry

    m = scenes.build_scene("practice").model
    cell = 0.008
    total0 = total1 = 0
    for i in range(m.nmesh):
        v = m.mesh_vert[m.mesh_vertadr[i]:m.mesh_vertadr[i] + m.mesh_vertnum[i]]
        f = m.mesh_face[m.mesh_faceadr[i]:m.mesh_faceadr[i] + m.mesh_facenum[i]]
        v2, f2 = geometry.cluster_mesh(v, f, cell)
        assert len(f2) > 0 and f2.max() < len(v2) and f2.min() >= 0
        assert np.all(f2[:, 0] != f2[:, 1]) and np.all(f2[:, 1] != f2[:, 2])
        # every kept vertex is within a cell diagonal of an original one, and every original within one of a kept one
        assert cKDTree(v).query(v2)[0].max() <= cell * np.sqrt(3)
        assert cKDTree(v2).query(v)[0].max() <= cell * np.sqrt(3)
        # the bounding box (the silhouette's extent) moves by less than a cell
        assert np.abs(v2.min(0) - v.min(0)).max() < cell and np.abs(v2.max(0) - v.max(0)).max() < cell
        total0, total1 = total0 + len(f), total1 + len(f2)
    assert total1 < 0.7 * total0  # and it is lower detail


def test_cell_zero_is_the_model_mesh():
    from study.teach import geometry

    v = np.random.default_rng(0).random((10, 3))
    f = np.array([[0, 1, 2], [3, 4, 5]])
    v2, f2 = geometry.cluster_mesh(v, f, 0.0)
    assert np.array_equal(v2, v) and np.array_equal(f2, f)
