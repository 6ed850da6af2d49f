"""The toolkit's steps on small known inputs."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from smcbench import graph
from smcbench.states import PatchStates


def test_transition_counts_stay_within_episodes_and_skip_unknown_states():
    states = np.array([0, 1, 1, 2, -1, 0, 2])
    episode = np.array([0, 0, 0, 0, 0, 1, 1])
    C = graph.transition_counts(states, episode, 3).toarray()
    expected = np.zeros((3, 3))
    expected[0, 1] = expected[1, 1] = expected[1, 2] = expected[0, 2] = 1
    np.testing.assert_array_equal(C, expected)     # 2 -> -1 skipped, 2 -> 0 crosses episodes
    T = graph.row_normalize(C)
    np.testing.assert_allclose(np.asarray(T.sum(axis=1)).ravel(), [1, 1, 0])
    A = graph.symmetrize(T)
    assert (A != A.T).nnz == 0 and A.diagonal().sum() == 0


def test_differential_counts_condition_on_the_command():
    states = np.array([0, 1, 0, 1, 0])
    command = np.array([[0], [1], [-1], [1], [2]])
    C, cmds = graph.differential_counts(states, command, np.zeros(5, int), 2)
    assert cmds.ravel().tolist() == [-1, 1, 2]
    dense = C.toarray()
    assert dense[0 * 3 + 1, 1] == 2 and dense[1 * 3 + 0, 0] == 1 and dense[1 * 3 + 2, 0] == 1


def test_patch_states_identity_and_unseen():
    rng = np.random.default_rng(0)
    sensor = rng.random((50, 9)).astype(np.float32)
    data = np.concatenate([sensor, sensor[:10]])
    ps = PatchStates().fit(data)
    assert ps.n_states == 50
    assert (ps.states_[50:] == ps.states_[:10]).all()
    new = rng.random((3, 9)).astype(np.float32)
    assert (ps.transform(np.concatenate([sensor[:2], new])) == np.r_[ps.states_[:2], -1, -1, -1]).all()
    salient = PatchStates(salient=0.1).fit(sensor)
    assert salient.n_states == 5 and (salient.states_ >= 0).sum() == 5


def test_recurrence_counts_find_states_that_move_together():
    # reference scene: states 0,1 (an "object") at x=0,1; 2,3 ("background") at x=5,6
    # scene 1: the object moved by +3, background redrawn (states 2,3 absent)
    # scene 2: the object moved by -1, background back (same place)
    states = np.array([0, 1, 2, 3, 0, 1, 0, 1, 2, 3])
    x = np.array([0, 1, 5, 6, 3, 4, -1, 0, 5, 6])
    episode = np.array([0, 0, 0, 0, 1, 1, 2, 2, 2, 2])
    R, presence = graph.recurrence_counts(states, x[:, None], episode, 4)
    R = R.toarray()
    assert R[0, 1] == 3 and R[2, 3] == 2 and R[0, 2] == 1      # only the reference scene
    assert presence.tolist() == [3, 3, 2, 2]


def test_knn_sparsify_keeps_the_strongest_links():
    W = sp.csr_matrix(np.array([[0, 3, 1, 2], [3, 0, 5, 1], [1, 5, 0, 4], [2, 1, 4, 0]], float))
    K = graph.knn_sparsify(W, 2).toarray()
    assert (np.count_nonzero(K, axis=1) == 2).all()
    assert K[0, 1] == 3 and K[0, 3] == 2 and K[0, 2] == 0


def test_labels_from_partition_uses_the_fallback_for_unknown_states():
    out = graph.labels_from_partition(np.array([0, 2, -1, 1]), np.array([5, 6, 7]), fallback=9)
    assert out.tolist() == [5, 7, 9, 6]
